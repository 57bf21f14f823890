"""Helpers for tests that run real rclpy nodes over DDS: spinning, a probe node."""

import time

from geometry_msgs.msg import Vector3Stamped, WrenchStamped
import rclpy
from std_msgs.msg import Float64

from quad_attitude_sim.attitude_sim import QOS


def spin_until(executor, predicate, timeout_s=5.0):
    """Spin executor until predicate() is true or timeout_s passes; return predicate()."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return predicate()
        executor.spin_once(timeout_sec=0.01)
    return True


def spin_for(executor, seconds):
    """Spin executor for a wall-clock duration."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.005)


def stamp_ns(msg):
    """Return a header stamp as integer nanoseconds."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Probe:
    """A node that plays the controller: publishes inputs, records the simulator's outputs."""

    def __init__(self, context, namespace, name='probe'):
        self.node = rclpy.create_node(name, namespace=namespace, context=context)
        self.omega = []
        self.energy = []
        self.torque_pub = self.node.create_publisher(Vector3Stamped, 'torque_cmd', QOS)
        self.disturbance_pub = self.node.create_publisher(WrenchStamped, 'disturbance', QOS)
        self.node.create_subscription(Vector3Stamped, 'angular_velocity', self.omega.append, QOS)
        self.node.create_subscription(Float64, 'kinetic_energy', self.energy.append, QOS)

    def connected(self):
        """Return True once both publishers have a subscriber and outputs are arriving."""
        return (self.torque_pub.get_subscription_count() > 0
                and self.disturbance_pub.get_subscription_count() > 0
                and len(self.omega) > 0)

    def send_torque(self, x, y, z, frame_id=''):
        msg = Vector3Stamped()
        msg.header.frame_id = frame_id
        msg.vector.x, msg.vector.y, msg.vector.z = float(x), float(y), float(z)
        self.torque_pub.publish(msg)

    def send_disturbance(self, torque, force=(0.0, 0.0, 0.0), frame_id=''):
        msg = WrenchStamped()
        msg.header.frame_id = frame_id
        w = msg.wrench
        w.torque.x, w.torque.y, w.torque.z = map(float, torque)
        w.force.x, w.force.y, w.force.z = map(float, force)
        self.disturbance_pub.publish(msg)
