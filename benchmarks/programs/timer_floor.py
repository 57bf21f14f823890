"""
A timer floor: a bare rclpy node whose only work is an empty steady-clock timer.

    python3 timer_floor.py --period S [--executor single|events] --ros-args ...

Spun by the package's node_main, in the executor the nodes use (or the one
named); prints 'ready' once made.
"""

import argparse
import sys

from quad_attitude_sim.ros import node_main
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.utilities import remove_ros_args


def main():
    """Run the timer node until SIGINT; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--period', type=float, required=True, help='timer period, s')
    parser.add_argument('--executor', choices=node_main.EXECUTORS,
                        help="node_main's executor kind (default: the nodes' own)")
    args = parser.parse_args(remove_ros_args(sys.argv)[1:])

    def make():
        node = rclpy.create_node('bench_timer_floor')
        node.create_timer(args.period, lambda: None,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        print('ready', flush=True)
        return node

    return node_main.run('bench_timer_floor', make,
                         spin=lambda node: node_main.spin(node, args.executor))


if __name__ == '__main__':
    sys.exit(main())
