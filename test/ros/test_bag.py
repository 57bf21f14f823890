"""MCAP bags (ros/bag.py): schemas from the installed interfaces, read back by other parsers."""

import os
import re
import subprocess
import sys

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Vector3Stamped, WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from quad_attitude_sim.ros import bag as bags
from rclpy.clock import Clock
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

TYPES = [Vector3Stamped, WrenchStamped, Float64, Imu, PoseStamped, DiagnosticArray]
# The ros2msg delimiter of rosbag2's MCAP storage, as its documentation states it.
SECTION = re.compile(r'\n={80}\nMSG: (\S+)\n')


def installed_msg(package, name):
    """Find share/<package>/msg/<name>.msg along AMENT_PREFIX_PATH and the Python prefix."""
    prefixes = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) + [sys.prefix]
    for prefix in filter(None, prefixes):
        path = os.path.join(prefix, 'share', package, 'msg', name + '.msg')
        if os.path.isfile(path):
            with open(path) as f:
                return f.read()
    raise AssertionError(f'{package}/msg/{name}.msg is not installed')


def closure(cls):
    """Return every message type cls needs, as 'pkg/Name', from rclpy's field type strings."""
    found, todo = set(), [cls]
    while todo:
        for field_type in todo.pop().get_fields_and_field_types().values():
            match = re.search(r'([a-z0-9_]+)/([A-Za-z0-9_]+)', field_type)
            if match and match.group(0) not in found:
                found.add(match.group(0))
                todo.append(getattr(__import__(f'{match.group(1)}.msg').msg, match.group(2)))
    return found


@pytest.mark.parametrize('cls', TYPES, ids=lambda c: c.__name__)
def test_schema_is_the_installed_definitions_with_every_dependency_once(cls):
    package = cls.__module__.split('.')[0]
    text = bags.message_definition(f'{package}/msg/{cls.__name__}')
    parts = SECTION.split(text)
    root, sections = parts[0], list(zip(parts[1::2], parts[2::2]))
    assert root == installed_msg(package, cls.__name__)
    names = [name for name, _ in sections]
    assert len(names) == len(set(names))
    assert set(names) == closure(cls)
    for name, body in sections:
        assert body == installed_msg(*name.split('/')), name


def test_dependencies_come_depth_first_in_sorted_order_as_rosbag2_writes_them():
    names = SECTION.findall(bags.message_definition('sensor_msgs/msg/Imu'))
    assert names == ['geometry_msgs/Quaternion', 'geometry_msgs/Vector3', 'std_msgs/Header',
                     'builtin_interfaces/Time']
    names = SECTION.findall(bags.message_definition('geometry_msgs/PoseStamped'))
    assert names == ['geometry_msgs/Pose', 'geometry_msgs/Point', 'geometry_msgs/Quaternion',
                     'std_msgs/Header', 'builtin_interfaces/Time']


def sample_messages():
    v = Vector3Stamped()
    v.header.stamp, v.header.frame_id = Time(sec=12, nanosec=500_000_000), 'base_link'
    v.vector.x, v.vector.y, v.vector.z = 1.5, -2.25, 1e-300
    imu = Imu()
    imu.header.frame_id = 'base_link'
    imu.orientation.x, imu.orientation.w = 0.6, 0.8
    imu.linear_acceleration_covariance[0] = -1.0
    pose = PoseStamped()
    pose.header.frame_id = 'world'
    pose.pose.orientation.z, pose.pose.orientation.w = -0.6, 0.8
    diagnostics = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name='sim', values=[KeyValue(key='steps', value='7')])])
    return {'/angular_velocity': v, '/imu': imu, '/pose': pose, '/kinetic_energy': Float64(
        data=0.125), '/diagnostics': diagnostics}


def fields(msg):
    """Return a message as nested plain values, for comparing two decoders' results."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return {f: fields(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if hasattr(msg, '__slots__') and not isinstance(msg, (str, bytes)):
        return {f: fields(getattr(msg, f)) for f in msg.__slots__}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ('array', 'ndarray'):
        return [fields(m) for m in msg]
    if isinstance(msg, bytes) and len(msg) == 1:
        return msg[0]   # a ROS byte: rclpy gives b'\x01', mcap_ros2 gives 1
    return msg


def test_a_written_bag_reads_back_with_mcap_and_decodes_with_rclpy_and_mcap_ros2(tmp_path):
    path = str(tmp_path / 'b.mcap')
    messages = sample_messages()
    writer = bags.BagWriter(path)
    for i, (topic, msg) in enumerate(messages.items()):
        writer.add_topic(topic, bags.type_name_of(type(msg)))
        writer.write(topic, serialize_message(msg), 1_000 + i, 900 + i, sequence=i)
    writer.close()
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        assert header.profile == 'ros2'
        assert summary.statistics.message_count == len(messages)
        assert {c.topic: (c.message_encoding, summary.schemas[c.schema_id].name)
                for c in summary.channels.values()} == {
            t: ('cdr', bags.type_name_of(type(m))) for t, m in messages.items()}
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert len(summary.chunk_indexes) >= 1
        got = list(reader.iter_decoded_messages())
    assert [c.topic for _, c, _, _ in got] == list(messages)
    for i, (schema, channel, record, decoded) in enumerate(got):
        original = messages[channel.topic]
        assert (record.log_time, record.publish_time, record.sequence) == (1_000 + i, 900 + i, i)
        assert deserialize_message(record.data, type(original)) == original
        # mcap_ros2 builds its decoder from the schema text alone, as Foxglove does.
        assert fields(decoded) == fields(original), channel.topic


def test_pkg_name_and_pkg_msg_name_are_one_topic_type(tmp_path):
    writer = bags.BagWriter(str(tmp_path / 'b.mcap'))
    first = writer.add_topic('/a', 'std_msgs/Float64')
    assert writer.add_topic('/a', 'std_msgs/msg/Float64') == first
    with pytest.raises(bags.BagError, match='already recorded as std_msgs/msg/Float64'):
        writer.add_topic('/a', 'std_msgs/msg/String')
    writer.close()


@pytest.mark.parametrize('name, words', [
    ('geometry_msgs/msg/NoSuchThing', 'is not installed'),
    ('no_such_pkg/msg/Thing', 'is not installed'),
    ('Vector3Stamped', 'not a message type name'),
    ('std_srvs/srv/Trigger', 'not a message type name'),
])
def test_unknown_types_are_one_clear_error(name, words):
    with pytest.raises(bags.BagError, match=words):
        bags.message_definition(name)


def test_unwritable_path_is_one_clear_error(tmp_path):
    (tmp_path / 'file').write_text('')
    with pytest.raises(bags.BagError, match='cannot write'):
        bags.BagWriter(str(tmp_path / 'file' / 'b.mcap'))


def test_publish_time_is_the_source_timestamp_else_the_receive_time():
    clock = Clock()
    before = clock.now().nanoseconds
    log, publish = bags.message_times(clock, {'source_timestamp': 42})
    assert publish == 42 and before <= log <= clock.now().nanoseconds
    log, publish = bags.message_times(clock, {'source_timestamp': 0})
    assert publish == log


def test_the_simulator_nodes_never_import_mcap():
    # mcap is the bag writers' dependency only; record is the control that does import it.
    code = ('import sys, importlib; importlib.import_module(sys.argv[1]); '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in ("mcap", "mcap_ros2")))')
    for module, imports in (('quad_attitude_sim.ros.attitude_sim', False),
                            ('quad_attitude_sim.ros.scenario', False),
                            ('quad_attitude_sim.ros.record', True)):
        out = subprocess.run([sys.executable, '-c', code, module], capture_output=True,
                             text=True, check=True).stdout.strip()
        assert (out != '[]') == imports, (module, out)
