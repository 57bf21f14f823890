"""
A separate ROS process for the robustness tests.

    python peer.py flood NAMESPACE SECONDS FX FY FZ
        publish torque_cmd as fast as possible for SECONDS, the last message being
        (FX, FY, FZ); print 'published N in S s'.
    python peer.py peer NAMESPACE
        a controller-like peer: subscribe angular_velocity and publish torque_cmd at
        50 Hz until killed; print 'ready' once connected.
    python peer.py graph NAMESPACE SECONDS [NODE]
        watch the ROS graph for SECONDS (less once NODE is seen); print 'nodes' and the
        names of the nodes discovered.
"""

import sys
import time

from geometry_msgs.msg import Vector3Stamped
from quad_attitude_sim.ros.qos import QOS
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException


def _torque(x, y, z):
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.y, msg.vector.z = x, y, z
    return msg


def flood(node, seconds, final):
    pub = node.create_publisher(Vector3Stamped, 'torque_cmd', QOS)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    messages = [_torque(0.001 * (i % 50), -0.001 * (i % 7), 0.0) for i in range(64)]
    count, started = 0, time.monotonic()
    end = started + seconds
    while True:
        for msg in messages:
            pub.publish(msg)
        count += len(messages)
        if time.monotonic() >= end:
            break
    pub.publish(_torque(*final))
    count += 1
    elapsed = time.monotonic() - started
    # Reliable delivery needs the writer alive until the reader has the last sample.
    pub.wait_for_all_acked(Duration(seconds=5))
    print(f'published {count} in {elapsed:.3f} s', flush=True)


def peer(node):
    pub = node.create_publisher(Vector3Stamped, 'torque_cmd', QOS)
    received = []
    node.create_subscription(Vector3Stamped, 'angular_velocity', received.append, QOS)
    node.create_timer(0.02, lambda: pub.publish(_torque(0.001, 0.0, 0.0)))
    deadline = time.monotonic() + 20.0
    while not received:
        if time.monotonic() > deadline:
            sys.exit('no angular_velocity from the node')
        rclpy.spin_once(node, timeout_sec=0.05)
    print('ready', flush=True)
    rclpy.spin(node)


def graph(node, seconds, wanted):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and wanted not in node.get_node_names():
        rclpy.spin_once(node, timeout_sec=0.1)
    print(' '.join(['nodes', *sorted(node.get_node_names())]), flush=True)


def main():
    mode, namespace = sys.argv[1], sys.argv[2]
    rclpy.init()
    node = rclpy.create_node(f'{mode}_peer', namespace=namespace)
    try:
        if mode == 'flood':
            flood(node, float(sys.argv[3]), tuple(float(v) for v in sys.argv[4:7]))
        elif mode == 'graph':
            graph(node, float(sys.argv[3]), sys.argv[4] if len(sys.argv) > 4 else None)
        else:
            peer(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
