"""The installed record executable over DDS: Ctrl-C, --duration, SIGKILL."""

import re
import signal
import time

from harness import executable, installed_config, NodeProcess, spin_until, stamp_ns, STEP_NS
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader, NonSeekingReader
import pytest
from quad_attitude_sim.ros.bag import message_class
from quad_attitude_sim.ros.qos import QOS
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64
from test_bag import check_rosbag2_metadata

SIM_TOPICS = ('angular_velocity', 'pose', 'imu', 'kinetic_energy')


def start_record(path, topics, namespace, *options):
    return NodeProcess(command=[executable('record'), '-o', str(path), *options, *topics,
                                '--ros-args'], namespace=namespace)


def recorded(process, topic):
    """Return the latest count the progress line shows for topic (0 before any)."""
    counts = re.findall(rf'(\d+) {re.escape(topic)}\b', process.output())
    return int(counts[-1]) if counts else 0


def wait_for(predicate, timeout_s):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def read_bag(path):
    """Return the summary and {topic: [(record, type name)]} in the order written."""
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        found = {}
        for schema, channel, record in reader.iter_messages(log_time_order=False):
            found.setdefault(channel.topic, []).append((record, schema.name))
    return summary, found


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_ends_a_recording_of_the_simulator_with_a_finished_file(tmp_path, namespace,
                                                                       signum):
    path = tmp_path / 'run.mcap'
    sim = NodeProcess('--params-file', installed_config(), namespace=namespace)
    rec = start_record(path, SIM_TOPICS, namespace)
    try:
        # One second of steps on every topic (80 at 80 Hz), counted by record's own line.
        assert wait_for(lambda: all(recorded(rec, f'{namespace}/{t}') >= 80
                                    for t in SIM_TOPICS), 30), rec.output()
    finally:
        code, output, _ = rec.finish(signum)
        sim.finish(signal.SIGINT)
    assert code == 0, output
    assert 'Traceback' not in output
    summary, found = read_bag(path)
    # The summary section exists only when the writer finished: statistics and indexes.
    assert summary is not None and summary.chunk_indexes
    names = {f'{namespace}/{t}' for t in SIM_TOPICS}
    assert set(found) == names
    assert summary.statistics.message_count == sum(len(v) for v in found.values())
    total = int(re.search(r'wrote (\d+) messages', output).group(1))
    assert total == summary.statistics.message_count
    for topic, items in found.items():
        kind = message_class(items[0][1])
        msgs = [deserialize_message(r.data, kind) for r, _ in items]
        assert all(r.publish_time < r.log_time for r, _ in items)
        assert all(a.log_time <= b.log_time for (a, _), (b, _) in zip(items, items[1:]))
        if hasattr(msgs[0], 'header'):
            # Reliable transport: every step from the first one recorded, none missing.
            stamps = [stamp_ns(m) for m in msgs]
            assert all(b - a == STEP_NS for a, b in zip(stamps, stamps[1:])), topic
    assert {items[0][1] for items in found.values()} == {
        'geometry_msgs/msg/Vector3Stamped', 'geometry_msgs/msg/PoseStamped',
        'sensor_msgs/msg/Imu', 'std_msgs/msg/Float64'}
    # What ros2 bag play would offer: attitude_sim's QoS on every topic, its type hashes.
    check_rosbag2_metadata(path, QOS, {t: items[0][1] for t, items in found.items()})


def publish_values(context, namespace, topic, values, subscribers=1):
    """Publish Float64 values on topic once record has subscribed; wait for their acks."""
    node = rclpy.create_node('values', namespace=namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        pub = node.create_publisher(Float64, topic, QOS)
        assert spin_until(executor, lambda: pub.get_subscription_count() >= subscribers, 20)
        for v in values:
            pub.publish(Float64(data=float(v)))
        assert pub.wait_for_all_acked(Duration(seconds=10))
    finally:
        executor.shutdown()
        node.destroy_node()


def test_duration_ends_by_itself_and_a_topic_found_later_is_recorded(tmp_path, context,
                                                                     namespace):
    path = tmp_path / 'late.mcap'
    # Started before any publisher exists: the type is learnt when one appears.
    rec = start_record(path, ['values', 'never_published'], namespace, '--duration', '4')
    publish_values(context, namespace, 'values', range(25))
    code, output, _ = rec.finish(timeout=20)
    assert code == 0, output
    assert f'{namespace}/never_published: no publisher appeared' in output
    summary, found = read_bag(path)
    assert summary is not None
    items = found[f'{namespace}/values']
    assert items[0][1] == 'std_msgs/msg/Float64'
    assert [deserialize_message(r.data, Float64).data for r, _ in items] == list(range(25))


def test_a_sigkilled_recording_is_readable_up_to_its_last_flushed_chunk(tmp_path, context,
                                                                        namespace):
    path = tmp_path / 'killed.mcap'
    topic = f'{namespace}/values'
    rec = start_record(path, ['values'], namespace, '--flush-period', '0.2')
    try:
        publish_values(context, namespace, 'values', range(50))
        assert wait_for(lambda: recorded(rec, topic) == 50, 10), rec.output()
        time.sleep(1.0)   # several flush periods: the 50 are on disk
        publish_values(context, namespace, 'values', range(50, 100))
    finally:
        rec.finish(signal.SIGKILL)
    with open(path, 'rb') as f:
        # No footer, so no summary: the seeking reader refuses the file...
        with pytest.raises(McapError):
            make_reader(f).get_summary()
        f.seek(0)
        # ...and the streaming reader yields every complete record in order, then stops
        # with the library's end-of-file error where the data ends.
        values = []
        with pytest.raises(EndOfFile):
            for _, channel, record in NonSeekingReader(f).iter_messages(log_time_order=False):
                values.append(deserialize_message(record.data, Float64).data)
    assert values == list(range(len(values)))
    print(f'[record] SIGKILL: {len(values)} of 100 messages readable (50 flushed before)')
    assert 50 <= len(values) <= 100
