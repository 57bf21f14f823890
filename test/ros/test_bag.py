"""MCAP bags (ros/bag.py): schemas from the installed interfaces, read back by other parsers."""

import os
import re
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Vector3Stamped, WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from quad_attitude_sim.ros import bag as bags
import rclpy
from rclpy.clock import Clock
from rclpy.duration import Duration, Infinite
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64
import yaml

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
    path = str(tmp_path / 'b.mcap')
    writer = bags.BagWriter(path)
    writer.add_topic('/a', 'std_msgs/Float64')
    writer.add_topic('/a', 'std_msgs/msg/Float64')
    with pytest.raises(bags.BagError, match='already recorded as std_msgs/msg/Float64'):
        writer.add_topic('/a', 'std_msgs/msg/String')
    writer.close()
    with open(path, 'rb') as f:
        channels = make_reader(f).get_summary().channels
    # One channel, with no message: declared topics are in the bag all the same.
    assert [c.topic for c in channels.values()] == ['/a']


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


# rosbag2's reading of the metadata ---------------------------------------------------
# What rosbag2_storage_mcap (jazzy) does in MCAPStorage::read_metadata and
# rosbag2_storage's YAML decoders, written again here from their source so that the
# test reads a bag the way `ros2 bag info` / `ros2 bag play` would.

# rmw's names of the policy values (rmw/qos_string_conversions.c); unknown names decode
# to the policy's UNKNOWN, as rmw_qos_*_policy_from_str does.
RMW_NAMES = {
    'history': {'system_default': 0, 'keep_last': 1, 'keep_all': 2},
    'reliability': {'system_default': 0, 'reliable': 1, 'best_effort': 2, 'best_available': 4},
    'durability': {'system_default': 0, 'transient_local': 1, 'volatile': 2,
                   'best_available': 4},
    'liveliness': {'system_default': 0, 'automatic': 1, 'manual_by_topic': 3,
                   'best_available': 5},
}
UNKNOWN = {'history': 3, 'reliability': 3, 'durability': 3, 'liveliness': 4}


def rosbag2_qos(node):
    """Decode one QoS as convert<rclcpp::QoS>::decode does: an int history means integers."""
    if isinstance(node['history'], int) and 0 <= node['history'] <= 3:
        policy = {name: int(node[name]) for name in RMW_NAMES}
    else:
        policy = {name: RMW_NAMES[name].get(node[name], UNKNOWN[name]) for name in RMW_NAMES}
    times = {name: (int(node[name]['sec']), int(node[name]['nsec']))
             for name in ('deadline', 'lifespan', 'liveliness_lease_duration')}
    return {**policy, 'depth': int(node['depth']), **times,
            'avoid_ros_namespace_conventions': bool(node['avoid_ros_namespace_conventions'])}


def rosbag2_qos_vector(text):
    """to_rclcpp_qos_vector: '' is no profile, else a YAML sequence of profiles."""
    if text == '':
        return []
    node = yaml.safe_load(text)
    assert isinstance(node, list), text
    return [rosbag2_qos(q) for q in node]


def rosbag2_read(path):
    """
    Return (metadata, channels) as rosbag2 reads an MCAP bag.

    metadata: the last 'rosbag2' record's serialized_metadata, decoded as
    convert<BagMetadata>::decode does for its version (the topics' QoS decoded),
    with ros_distro taken from ROS_DISTRO where present; channels: topic ->
    (offered QoS decoded, topic_type_hash, message count from the statistics).
    """
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        names = [m.name for m in summary.metadata_indexes]
        records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
    assert records, names
    metadata = None
    for record in records:
        metadata = yaml.safe_load(record.metadata['serialized_metadata'])
        metadata['ros_distro'] = record.metadata.get('ROS_DISTRO', metadata.get('ros_distro'))
    version = metadata['version']
    for info in metadata['topics_with_message_count']:
        topic = info['topic_metadata']
        offered = topic['offered_qos_profiles']
        if version >= 9:
            assert isinstance(offered, list), offered
            topic['offered_qos_profiles'] = [rosbag2_qos(q) for q in offered]
        else:
            assert isinstance(offered, str), offered
            topic['offered_qos_profiles'] = rosbag2_qos_vector(offered)
    channels = {}
    for channel_id, channel in summary.channels.items():
        channels[channel.topic] = (
            rosbag2_qos_vector(channel.metadata['offered_qos_profiles']),
            channel.metadata['topic_type_hash'],
            summary.statistics.channel_message_counts.get(channel_id, 0))
    return metadata, channels, summary.statistics


# /rosout's channel metadata in rosbag2's own bag (ros2/rosbag2, jazzy branch,
# rosbag2_cpp/test/rosbag2_cpp/bags/only_topics.mcap, metadata version 8), verbatim.
ROSBAG2_ROSOUT_QOS = (
    '- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n'
    '    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 10\n    nsec: 0\n'
    '  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n'
    '    nsec: 854775807\n  avoid_ros_namespace_conventions: false')
# The keys of that bag's serialized_metadata, in its order, and of each topic's entry.
ROSBAG2_METADATA_KEYS = ['version', 'storage_identifier', 'duration', 'starting_time',
                         'message_count', 'topics_with_message_count', 'compression_format',
                         'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                         'ros_distro']
ROSBAG2_TOPIC_KEYS = ['name', 'type', 'serialization_format', 'offered_qos_profiles',
                      'type_description_hash']


def rosout_qos():
    """Return the QoS the graph reports for a /rosout publisher, as in rosbag2's bag."""
    qos = QoSProfile(history=HistoryPolicy.UNKNOWN, depth=0,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     liveliness=LivelinessPolicy.AUTOMATIC)
    qos.deadline = qos.liveliness_lease_duration = Infinite
    qos.lifespan = Duration(seconds=10)
    return qos


def test_version_8_writes_the_qos_as_rosbag2s_own_bag_does_with_integers():
    assert bags.offered_qos_profiles([rosout_qos()], version=8) == ROSBAG2_ROSOUT_QOS


def test_version_9_writes_rmw_names_and_both_decode_to_the_same_profile():
    text = bags.offered_qos_profiles([rosout_qos()], version=9)
    entry = yaml.safe_load(text)[0]
    assert (entry['history'], entry['reliability'], entry['durability'],
            entry['liveliness']) == ('unknown', 'reliable', 'transient_local', 'automatic')
    assert rosbag2_qos_vector(text) == rosbag2_qos_vector(ROSBAG2_ROSOUT_QOS)
    assert rosbag2_qos_vector(text)[0]['lifespan'] == (10, 0)
    # The layout is rosbag2's, key for key; only the enums' spelling differs.
    assert [line.split(':')[0] for line in text.split('\n')] == [
        line.split(':')[0] for line in ROSBAG2_ROSOUT_QOS.split('\n')]


def test_yaml_text_quotes_what_yaml_would_read_differently():
    node = {'a': '', 'b': 'true', 'c': '12', 'd': '/uav1/pose', 'e': 'x: y', 'f': None,
            'g': [], 'h': 'line\nbreak', 'i': False, 'j': [{'k': 1}]}
    assert yaml.safe_load(bags.yaml_text(node)) == {**node, 'f': None}
    assert bags.yaml_text([]) == '[]'


@pytest.mark.parametrize('name, words', [(3, 'integer from 4 to 9'), (10, 'integer from 4'),
                                         ('9', 'integer from 4')])
def test_an_unknown_metadata_version_is_refused_and_no_file_is_made(tmp_path, name, words):
    with pytest.raises(bags.BagError, match=words):
        bags.BagWriter(str(tmp_path / 'b.mcap'), version=name)
    assert not (tmp_path / 'b.mcap').exists()


def test_type_hash_of_the_installed_definition_is_the_one_the_graph_gives(context):
    node = rclpy.create_node('hashes', context=context)
    try:
        for i, cls in enumerate(TYPES):
            node.create_publisher(cls, f'/hash_{i}', 10)
        for i, cls in enumerate(TYPES):
            deadline = time.monotonic() + 5.0
            while not node.get_publishers_info_by_topic(f'/hash_{i}'):
                assert time.monotonic() < deadline
                time.sleep(0.01)
            info = node.get_publishers_info_by_topic(f'/hash_{i}')[0]
            assert str(info.topic_type_hash).startswith('RIHS01_')
            assert bags.type_hash(bags.type_name_of(cls)) == str(info.topic_type_hash)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('version', [8, 9])
def test_a_bag_of_live_publishers_carries_their_qos_hash_and_rosbag2s_metadata(
        tmp_path, context, namespace, version):
    node = rclpy.create_node('offers', namespace=namespace, context=context)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    lossy = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    lossy.lifespan = Duration(seconds=2, nanoseconds=500_000_000)
    topics = {f'{namespace}/latched': (Float64, [latched]),
              f'{namespace}/lossy': (Vector3Stamped, [lossy, QoSProfile(depth=10)]),
              f'{namespace}/silent': (Imu, [QoSProfile(depth=10)])}
    try:
        for topic, (cls, profiles) in topics.items():
            for qos in profiles:
                node.create_publisher(cls, topic, qos)
        for topic, (_, profiles) in topics.items():
            deadline = time.monotonic() + 5.0
            while len(node.get_publishers_info_by_topic(topic)) < len(profiles):
                assert time.monotonic() < deadline, topic
                time.sleep(0.01)
        path = str(tmp_path / 'live.mcap')
        writer = bags.BagWriter(path, version=version, distro='jazzy')
        offers = {}
        for topic, (cls, _) in topics.items():
            offers[topic] = node.get_publishers_info_by_topic(topic)
            writer.add_topic(topic, bags.type_name_of(cls), offers[topic])
        log_times = [5_000, 6_000, 7_500]
        for log_time, topic in zip(log_times, [f'{namespace}/latched', f'{namespace}/lossy',
                                               f'{namespace}/latched']):
            writer.write(topic, serialize_message(topics[topic][0]()), log_time, log_time - 1)
        writer.close()
    finally:
        node.destroy_node()

    metadata, channels, statistics = rosbag2_read(path)
    assert list(metadata) == ROSBAG2_METADATA_KEYS
    assert metadata['version'] == version and metadata['storage_identifier'] == 'mcap'
    assert metadata['ros_distro'] == 'jazzy'
    assert metadata['message_count'] == statistics.message_count == 3
    assert metadata['starting_time']['nanoseconds_since_epoch'] == 5_000
    assert metadata['duration']['nanoseconds'] == 2_500
    assert metadata['relative_file_paths'] == ['live.mcap']
    assert metadata['files'][0]['message_count'] == 3
    by_name = {t['topic_metadata']['name']: t for t in metadata['topics_with_message_count']}
    assert set(by_name) == set(channels) == set(topics)
    for topic, (cls, profiles) in topics.items():
        offered, hash_string, count = channels[topic]
        expected = [rosbag2_qos(bags.qos_profile_node(o.qos_profile, 8)) for o in offers[topic]]
        # What rosbag2 reads back is what the graph offered, publisher by publisher.
        assert sorted(offered, key=repr) == sorted(expected, key=repr), topic
        assert ([(q['reliability'], q['durability']) for q in offered]
                == [(int(o.qos_profile.reliability), int(o.qos_profile.durability))
                    for o in offers[topic]])
        assert hash_string == str(offers[topic][0].topic_type_hash) == bags.type_hash(
            bags.type_name_of(cls))
        entry = by_name[topic]
        assert list(entry['topic_metadata']) == ROSBAG2_TOPIC_KEYS
        assert entry['topic_metadata']['offered_qos_profiles'] == offered
        assert entry['topic_metadata']['type_description_hash'] == hash_string
        assert entry['message_count'] == count == {'latched': 2, 'lossy': 1,
                                                   'silent': 0}[topic.rsplit('/', 1)[1]]
    # The enums are spelled for the declared version: integers below 9, rmw's names from 9.
    with open(path, 'rb') as f:
        texts = [c.metadata['offered_qos_profiles']
                 for c in make_reader(f).get_summary().channels.values()]
    spelled = {type(entry[key]) for text in texts for entry in yaml.safe_load(text)
               for key in ('history', 'reliability', 'durability', 'liveliness')}
    assert spelled == ({int} if version < 9 else {str})
    lossy_offer = [q for q in channels[f'{namespace}/lossy'][0] if q['reliability'] == 2]
    assert lossy_offer and lossy_offer[0]['lifespan'] == (2, 500_000_000)
    assert {q['durability'] for q in channels[f'{namespace}/latched'][0]} == {1}


def test_an_empty_bag_has_rosbag2s_metadata_with_no_topic(tmp_path):
    path = str(tmp_path / 'empty.mcap')
    bags.BagWriter(path).close()
    metadata, channels, _ = rosbag2_read(path)
    assert channels == {} and metadata['topics_with_message_count'] == []
    assert metadata['message_count'] == 0 and metadata['duration']['nanoseconds'] == 0
    assert metadata['starting_time']['nanoseconds_since_epoch'] == 2 ** 63 - 1


def check_rosbag2_metadata(path, qos, topics):
    """
    Check a recorded bag as rosbag2 reads it.

    Every channel of topics (name -> type name) offered by at least one publisher,
    all with qos's reliability and durability; the type hash of the installed
    definition; the counts in the serialized metadata.
    """
    metadata, channels, statistics = rosbag2_read(path)
    assert set(channels) == set(topics)
    assert metadata['version'] == bags.METADATA_VERSION
    assert metadata['ros_distro'] == bags.ros_distro()
    assert metadata['message_count'] == statistics.message_count
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in metadata['topics_with_message_count']}
    for topic, type_name in topics.items():
        offered, hash_string, count = channels[topic]
        assert offered, f'{topic}: no offered QoS'
        assert {(q['reliability'], q['durability']) for q in offered} == {
            (int(qos.reliability), int(qos.durability))}, topic
        assert hash_string == bags.type_hash(type_name) and hash_string.startswith('RIHS01_')
        assert counts[topic] == count
