"""
The closed loop's floor: two bare rclpy processes bouncing one Vector3Stamped.

    python3 bounce.py ping|pong --report-period S --ros-args ...

'ping' publishes on ping and takes pong, 'pong' the other way round, with the
nodes' QoS (reliable, keep last 10). 'ping' sends the first message once its
writer has matched a reader; each side answers every message it takes, holding
the answer until its own writer has matched (as attitude_controller does), so
there is exactly one message in flight. 'ping' prints 'count <monotonic ns>
<messages taken>' every report period (s). Spun by ``rclpy.spin``. With ``--imu``
the lockstep pair's message types: 'ping' sends a sensor_msgs/Imu and 'pong' answers
each with a Vector3Stamped of its stamp (the simulator's imu out, the command back).
"""

import argparse
import sys
import time

from geometry_msgs.msg import Vector3Stamped
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import Imu


def main():
    """Bounce the message until SIGINT; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('role', choices=('ping', 'pong'))
    parser.add_argument('--report-period', type=float, default=1.0, help='s')
    parser.add_argument('--imu', action='store_true',
                        help="ping sends Imu, pong answers Vector3Stamped (the pair's types)")
    args = parser.parse_args(remove_ros_args(sys.argv)[1:])
    role = args.role
    rclpy.init(args=sys.argv)
    node = rclpy.create_node('bench_bounce_' + role)
    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                     depth=10)
    state = {'matched': 0, 'held': None, 'count': 0, 'kicked': False}

    def on_matched(info):
        state['matched'] = info.current_count
        if not info.current_count:
            return
        if role == 'ping' and not state['kicked']:
            state['kicked'] = True
            pub.publish(out_type())
        elif state['held'] is not None:
            pub.publish(state['held'])
            state['held'] = None

    out_topic, in_topic = ('ping', 'pong') if role == 'ping' else ('pong', 'ping')
    ping_type = Imu if args.imu else Vector3Stamped
    out_type, in_type = ((ping_type, Vector3Stamped) if role == 'ping'
                         else (Vector3Stamped, ping_type))
    pub = node.create_publisher(out_type, out_topic, qos,
                                event_callbacks=PublisherEventCallbacks(matched=on_matched))
    answer = out_type()

    def on_message(msg):
        state['count'] += 1
        if out_type is not in_type:
            answer.header.stamp = msg.header.stamp
            msg = answer
        if state['matched']:
            pub.publish(msg)
        else:
            state['held'] = msg

    node.create_subscription(in_type, in_topic, on_message, qos)
    if role == 'ping':
        node.create_timer(args.report_period, lambda: print(
            'count', time.monotonic_ns(), state['count'], flush=True),
            clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
