"""
A controller node that misbehaves on purpose, for the node campaign's fault tests.

``python bad_controller.py PID_DIR [MODE]`` answers each imu with a zero torque stamped
with the imu's stamp, as the node contract asks, except in the way MODE says (without
MODE, the mode is chosen by the vehicle: run<i> takes MODES[i % len(MODES)]):

* ``ok``: never misbehaves;
* ``silent``: reads imu and never answers;
* ``conflict``: answers state ANSWERS a second time, with another command;
* ``stamp``: answers state ANSWERS with a stamp 1 ns late;
* ``nan``: answers state ANSWERS with a NaN torque;
* ``die``: ends its process (status 3) after answering ANSWERS states.

It writes its process id to PID_DIR/<pid> at start, so a test can check that no process
outlives the campaign. A real rclpy node over real DDS.
"""

import math
import os
import sys

from geometry_msgs.msg import Vector3Stamped
from quad_attitude_sim.ros.qos import QOS
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Imu

MODES = ('ok', 'silent', 'conflict', 'stamp', 'nan', 'die')
ANSWERS = 5


class BadController(Node):
    """Answer imu with zero torque, misbehaving as mode says."""

    def __init__(self, mode):
        super().__init__('bad_controller')
        if mode is None:
            index = int(self.get_namespace().rsplit('run', 1)[1])
            mode = MODES[index % len(MODES)]
        self.mode = mode
        self.answered = 0
        self.pub = self.create_publisher(Vector3Stamped, 'torque_cmd', QOS)
        self.create_subscription(Imu, 'imu', self.on_imu, QOS)

    def send(self, stamp, x=0.0, late_ns=0):
        msg = Vector3Stamped()
        msg.header.stamp = stamp
        msg.header.stamp.nanosec += late_ns
        msg.vector.x = x
        self.pub.publish(msg)

    def on_imu(self, msg):
        at = self.answered == ANSWERS
        if self.mode == 'silent':
            return
        if self.mode == 'die' and at:
            os._exit(3)
        if self.mode == 'stamp' and at:
            self.send(msg.header.stamp, late_ns=1)
        elif self.mode == 'nan' and at:
            self.send(msg.header.stamp, x=math.nan)
        else:
            self.send(msg.header.stamp)
            if self.mode == 'conflict' and at:
                self.send(msg.header.stamp, x=0.01)
        self.answered += 1


def main():
    pid_dir = sys.argv[1]
    mode = sys.argv[2] if len(sys.argv) > 2 and not sys.argv[2].startswith('--') else None
    open(os.path.join(pid_dir, str(os.getpid())), 'w').close()
    rclpy.init()
    node = BadController(mode)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
