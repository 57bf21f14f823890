"""
``record``: topics into one MCAP bag, where ``ros2 bag record`` is not available.

    record [-o FILE] [--duration S] TOPIC [TOPIC ...] [--ros-args ...]

Each topic's type comes from the graph: the recorder subscribes once a
publisher of the topic shows up (so it may start before the publishers) and
stores the serialised messages as they arrived, in the bag format of
:mod:`quad_attitude_sim.ros.bag`, with the publishers' offered QoS and
type hash on each channel so that ``ros2 bag play`` offers what they did.
It runs until Ctrl-C, SIGTERM or ``--duration`` s of wall time, showing a
progress line about once a second, and always ends with a finished file
(summary and indexes written). The open
chunk is written out every ``--flush-period`` s, so a recorder killed with
SIGKILL leaves a file that streaming readers read up to its last flushed chunk.
"""

import argparse
import os
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from . import bag as bags
from . import node_main, parameters
from .node_main import StartupError

NODE_NAME = 'record'
# Seconds between graph look-ups for topics that have no publisher yet, and between
# progress lines.
DISCOVERY_PERIOD_S = 0.1
PROGRESS_PERIOD_S = 1.0


def _parse(argv):
    parser = argparse.ArgumentParser(
        prog=NODE_NAME, description='Record ROS 2 topics into one MCAP file (cdr messages, '
        'ros2msg schemas), until Ctrl-C or --duration.')
    parser.add_argument('topics', nargs='+', metavar='TOPIC',
                        help="topic names; relative ones resolve in the node's namespace")
    parser.add_argument('-o', '--output', metavar='FILE',
                        help='the .mcap file to write (default: record_<date>_<time>.mcap)')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='stop after S s of wall time (default: 0, until Ctrl-C)')
    parser.add_argument('--flush-period', type=float, default=1.0, metavar='S',
                        help='write the open chunk every S s, the most a SIGKILL can lose '
                             '(default: 1)')
    parser.add_argument('--chunk-size', type=int, default=bags.CHUNK_SIZE, metavar='BYTES',
                        help=f'bytes per chunk before it is written (default: {bags.CHUNK_SIZE})')
    args = parser.parse_args(argv)
    for name, value in (('--duration', args.duration), ('--flush-period', args.flush_period)):
        if not (0.0 <= value < float('inf')):
            parser.error(f'{name} must be finite and >= 0 (s), got {value}')
    if args.chunk_size < 1:
        parser.error(f'--chunk-size must be >= 1 (bytes), got {args.chunk_size}')
    if args.output is None:
        args.output = time.strftime('record_%Y_%m_%d-%H_%M_%S.mcap')
    return args


def _qos(publishers):
    """Match the publishers' QoS as rosbag2 does: reliable or transient only if all are."""
    def every(attribute, value):
        return all(getattr(p.qos_profile, attribute) == value for p in publishers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=bags.RECORD_DEPTH,
        reliability=(ReliabilityPolicy.RELIABLE if every('reliability', ReliabilityPolicy.RELIABLE)
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL
                    if every('durability', DurabilityPolicy.TRANSIENT_LOCAL)
                    else DurabilityPolicy.VOLATILE))


class Record(Node):
    """Subscribe to topics as their publishers appear; write every message to one bag."""

    def __init__(self, args, stream=sys.stdout, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            parameters.check_overrides(
                self, known_text='none (its options are command-line arguments: record --help)')
        except StartupError:
            self.destroy_node()
            raise
        self._args = args
        self._stream = stream
        self._tty = stream.isatty()
        try:
            self.bag = bags.BagWriter(args.output, chunk_size=args.chunk_size)
        except bags.BagError as error:
            self.destroy_node()
            raise StartupError(str(error)) from None
        # Fully qualified names, as rosbag2 records them.
        self.pending = [self.resolve_topic_name(t) for t in dict.fromkeys(args.topics)]
        self.recording = {}      # topic -> type name
        self._started = time.monotonic()
        self._flushed = 0
        self._clock = self.get_clock()
        self.create_timer(DISCOVERY_PERIOD_S, self._discover)
        if args.flush_period > 0.0:
            self.create_timer(args.flush_period, self._flush)
        self.create_timer(PROGRESS_PERIOD_S, self._progress)
        self.get_logger().info(f'recording {", ".join(self.pending)} into {args.output}')
        self._discover()

    @property
    def done(self):
        """Return True once --duration has passed (never without one)."""
        return 0.0 < self._args.duration <= time.monotonic() - self._started

    def _discover(self):
        for topic in list(self.pending):
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            types = sorted({p.topic_type for p in publishers})
            if len(types) > 1:
                self.get_logger().warning(f'{topic} is published with several types {types}; '
                                          f'recording {types[0]}')
            try:
                # Their QoS and type hash go into the channel, as rosbag2 records them.
                self.bag.add_topic(topic, types[0], publishers)
                msg_type = bags.message_class(types[0])
            except bags.BagError as error:
                self.get_logger().error(f'{topic} not recorded: {error}')
                self.pending.remove(topic)
                continue
            self.create_subscription(msg_type, topic,
                                     bags.recording_callback(self.bag, topic, self._clock),
                                     _qos(publishers), raw=True)
            self.pending.remove(topic)
            self.recording[topic] = types[0]
            self.get_logger().info(f'subscribed to {topic} ({types[0]})')

    def _flush(self):
        count = self.bag.message_count
        if count != self._flushed:
            self._flushed = count
            self.bag.flush()

    def progress_line(self):
        """Return the progress line: elapsed s, messages per topic, topics still waited for."""
        elapsed = time.monotonic() - self._started
        counts = ', '.join(f'{self.bag.counts[t]} {t}' for t in self.recording) or 'no topic yet'
        waiting = f'; waiting for {", ".join(self.pending)}' if self.pending else ''
        total = f' / {self._args.duration:g}' if self._args.duration else ''
        return f'recording {elapsed:5.1f}{total} s: {counts}{waiting}'

    def _progress(self):
        line = self.progress_line()
        print(('\r' + line) if self._tty else line, end='' if self._tty else '\n',
              file=self._stream, flush=True)

    def finish(self):
        """Close the bag (summary and indexes) and print what it holds."""
        if self.bag.closed:
            return
        self.bag.close()
        if self._tty:
            print(file=self._stream)
        for topic in self.recording:
            print(f'{topic}: {self.bag.counts[topic]} messages ({self.recording[topic]})',
                  file=self._stream)
        for topic in self.pending:
            print(f'{topic}: no publisher appeared, not recorded', file=self._stream)
        print(f'wrote {self.bag.message_count} messages to {os.path.abspath(self.bag.path)}',
              file=self._stream, flush=True)


def _spin(node):
    try:
        while not node.done:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        # Also on Ctrl-C and SIGTERM (rclpy shuts the context down and spin_once raises).
        node.finish()


def main(argv=None):
    """Record the topics named on the command line; return the exit status."""
    argv = sys.argv if argv is None else argv
    args = _parse(remove_ros_args(argv)[1:])
    return node_main.run(NODE_NAME, lambda: Record(args), spin=_spin, args=argv)


if __name__ == '__main__':
    sys.exit(main())
