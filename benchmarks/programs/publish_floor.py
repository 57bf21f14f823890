"""
A publish floor: a bare rclpy node whose only work is publishing.

    python3 publish_floor.py TOPIC:TYPE[,TOPIC:TYPE...] --step-ns NS --slice-ns NS
        [--period S] [--no-executor] --ros-args ...

Each iteration publishes one reusable message per topic (TYPE: Vector3Stamped,
Imu or Float64), the stamped ones stamped iteration x step_ns, so that a probe
counts iterations from stamps as it counts a node's steps. It publishes as the
nodes do, through the publisher's handle (no rclpy type check or guard). A
steady-clock timer drives it: period 0.0 is the free-run slice loop (iterations
back to back for slice_ns ns, then the executor), any other period one iteration
per tick (s). Spun by the package's node_main, as the nodes are. With
--no-executor there is no timer and the executor is never spun: iterations back
to back until SIGINT, the cheapest rclpy publishing loop (a node that serves
nothing). Prints 'ready' once made.
"""

import argparse
import sys
import time

from geometry_msgs.msg import Vector3Stamped
from quad_attitude_sim.ros import node_main
from quad_attitude_sim.ros.qos import QOS
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

TYPES = {'Vector3Stamped': Vector3Stamped, 'Imu': Imu, 'Float64': Float64}


class Floor(Node):
    """Publish the topics' messages, one each per iteration."""

    def __init__(self, topics, step_ns, slice_ns, period):
        super().__init__('bench_publish_floor')
        self.outputs = [(self.create_publisher(TYPES[kind], topic, QOS).handle.publish,
                         TYPES[kind]()) for topic, kind in topics]
        self.stamped = [msg for _, msg in self.outputs if hasattr(msg, 'header')]
        self.step_ns, self.slice_ns, self.period = step_ns, slice_ns, period
        self.iteration = 0
        if period is not None:
            self.create_timer(period, self.on_timer,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        print('ready', flush=True)

    def iterate(self):
        """Stamp and publish every message once."""
        self.iteration += 1
        sec, nanosec = divmod(self.iteration * self.step_ns, 1_000_000_000)
        for msg in self.stamped:
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        for send, msg in self.outputs:
            send(msg)

    def on_timer(self):
        """Iterate once, or for a whole slice in the free run."""
        deadline = time.monotonic_ns() + self.slice_ns
        self.iterate()
        while self.period == 0.0 and time.monotonic_ns() < deadline:
            self.iterate()


def main():
    """Run the floor node until SIGINT; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('topics', help='TOPIC:TYPE pairs, comma-separated')
    parser.add_argument('--step-ns', type=int, required=True, help='stamp per iteration, ns')
    parser.add_argument('--slice-ns', type=int, required=True, help='free-run slice, ns')
    parser.add_argument('--period', type=float, default=0.0, help='timer period, s')
    parser.add_argument('--no-executor', action='store_true',
                        help='no timer, no executor: iterate back to back until SIGINT')
    args = parser.parse_args(remove_ros_args(sys.argv)[1:])
    topics = [tuple(pair.split(':')) for pair in args.topics.split(',')]
    period = None if args.no_executor else args.period
    return node_main.run('bench_publish_floor', lambda: Floor(
        topics, args.step_ns, args.slice_ns, period),
        spin=no_executor if args.no_executor else node_main.spin)


def no_executor(node):
    """Iterate until SIGINT shuts the context down (rclpy's handler does)."""
    iterate, ok = node.iterate, node.context.ok
    while ok():
        iterate()


if __name__ == '__main__':
    sys.exit(main())
