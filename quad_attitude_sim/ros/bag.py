"""
MCAP bags as rosbag2 writes them, for the demo and the ``record`` executable.

One channel per topic, ``cdr`` messages (the bytes DDS carried), ``ros2msg``
schemas built from the installed interface definitions
(``share/<pkg>/msg/<Name>.msg``) with their dependencies concatenated in the
convention of rosbag2's MCAP storage: the type's own text first, then for each
dependency (depth first, in sorted order, each once) a line of 80 ``=``, a line
``MSG: <pkg>/<Name>`` and that type's text. ``ros2 bag info`` / ``ros2 bag play``
with a system ROS, Foxglove and PlotJuggler open such a file.

Each message's log time is its receive time (the recording node's clock when
the callback ran, as rosbag2 records it) and its publish time is the DDS source
timestamp from the subscription's message info, or the receive time where the
middleware gives none.

What ``ros2 bag play`` needs to replay a topic as it was recorded is written as
rosbag2's MCAP storage plugin writes it (``rosbag2_storage_mcap``, Jazzy): per
channel the metadata ``offered_qos_profiles`` (the publishers' QoS as rosbag2's
YAML list) and ``topic_type_hash`` (``RIHS01_...``), and a metadata record
named ``rosbag2`` whose ``serialized_metadata`` is the bag's metadata YAML
(version, duration, starting time, message counts per topic, ``ros_distro``),
beside ``ROS_DISTRO``. QoS enums are integers below metadata version 9 and
rmw's strings from 9 on, as rosbag2 encodes and decodes them by the version
the bag declares. Nothing here is imported by the simulator's nodes.
"""

import importlib
import json
import os
import re

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, LIBRARY_IDENTIFIER, Writer
from rosidl_parser.definition import NamespacedType

__all__ = ['BagError', 'BagWriter', 'DELIMITER', 'METADATA_VERSION', 'interface_path',
           'message_class', 'message_definition', 'message_times', 'offered_qos_profiles',
           'qos_profile_node', 'recording_callback', 'ros_distro', 'type_hash', 'type_name_of',
           'yaml_text']

DELIMITER = '=' * 80
# Bytes of serialised messages per chunk before the chunk is compressed and written.
CHUNK_SIZE = 256 * 1024
# Subscription queue of a recorder: one that falls behind for a moment (a loaded
# machine, a burst of steps) keeps every message instead of the newest few.
RECORD_DEPTH = 1000
_SEQUENCE_MOD = 2 ** 32   # MCAP's sequence field is uint32; DDS counts in int64
# rosbag2's BagMetadata version on Jazzy (rosbag2_storage/bag_metadata.hpp).
METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
# The distribution this package and its rclpy wheels are built for.
DEFAULT_ROS_DISTRO = 'jazzy'
_NS_PER_S = 1_000_000_000
# rosbag2's starting time of a bag without messages (the largest int64, in ns).
_INFINITE_NS = 2 ** 63 - 1
# rmw's names of the QoS policy values (rmw/qos_string_conversions.c), by enum value;
# rosbag2 writes 'unknown' where rmw has no name.
_POLICY_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                   5: 'best_available'},
}
_PLAIN = re.compile(r'[A-Za-z_/][A-Za-z0-9_/.\-]*\Z')
_YAML_WORDS = {'true', 'false', 'yes', 'no', 'on', 'off', 'null', 'y', 'n', '~'}


class BagError(Exception):
    """A bag cannot be written as asked (unknown type, missing definition, bad path)."""


def message_class(type_name):
    """Return the Python class of a ROS 2 message type 'pkg/msg/Name' (or 'pkg/Name')."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise BagError(f"'{type_name}' is not a message type name like pkg/msg/Name")
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise BagError(f"message type '{type_name}' is not installed") from None


def type_name_of(cls):
    """Return the ROS 2 type name 'pkg/msg/Name' of a message class."""
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def interface_path(package, name):
    """
    Return the path of the installed definition ``share/<package>/msg/<name>.msg``.

    The package is looked up in the ament index as rosbag2 does; where it is not
    there (the wheels-only set-up installs interfaces into the Python prefix
    without registering that prefix) the prefix of the installed Python package
    is used: ``<prefix>/lib/pythonX.Y/site-packages/<package>`` beside
    ``<prefix>/share/<package>``.
    """
    try:
        share = get_package_share_directory(package)
    except (PackageNotFoundError, OSError):   # OSError: no AMENT_PREFIX_PATH at all
        module = importlib.import_module(package)
        prefix = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
            os.path.dirname(os.path.abspath(module.__file__))))))
        share = os.path.join(prefix, 'share', package)
    path = os.path.join(share, 'msg', name + '.msg')
    if not os.path.isfile(path):
        raise BagError(f'no installed definition {package}/msg/{name}.msg (looked for {path})')
    return path


def _read(package, name):
    with open(interface_path(package, name)) as f:
        return f.read()


def _dependencies(cls):
    """Return the message types cls's fields use directly, as (package, name), sorted."""
    found = set()
    for slot in cls.SLOT_TYPES:
        # Arrays and sequences wrap their element type.
        while hasattr(slot, 'value_type'):
            slot = slot.value_type
        if isinstance(slot, NamespacedType):
            found.add((slot.namespaces[0], slot.name))
    # Sorted as rosbag2 sorts the names 'pkg/Name'.
    return sorted(found, key='/'.join)


def message_definition(type_name):
    """
    Return the ``ros2msg`` schema text of a message type, dependencies included.

    The texts are the installed ``.msg`` files, verbatim; dependencies follow
    depth first in sorted order, each once, as rosbag2's MCAP storage writes them.
    """
    root = message_class(type_name)
    seen = set()

    def text_of(cls):
        package = cls.__module__.split('.')[0]
        text = _read(package, cls.__name__)
        for dep_package, dep_name in _dependencies(cls):
            if (dep_package, dep_name) in seen:
                continue
            seen.add((dep_package, dep_name))
            dep = getattr(importlib.import_module(f'{dep_package}.msg'), dep_name)
            text += f'\n{DELIMITER}\nMSG: {dep_package}/{dep_name}\n' + text_of(dep)
        return text
    return text_of(root)


def type_hash(type_name):
    """
    Return the type hash ('RIHS01_...') of a message type from its installed definition.

    rosidl installs ``share/<pkg>/msg/<Name>.json`` beside the ``.msg``; its
    ``type_hashes`` list holds the hash of the type and of each type it uses. The
    type's own is the value rclpy gives as ``topic_type_hash`` for a publisher of
    it. '' where the file is missing.
    """
    cls = message_class(type_name)
    try:
        path = interface_path(cls.__module__.split('.')[0], cls.__name__)
    except BagError:
        return ''
    try:
        with open(path[:-len('.msg')] + '.json') as f:
            hashes = json.load(f)['type_hashes']
    except (OSError, ValueError, KeyError):
        return ''
    full_name = type_name_of(cls)
    return next((h['hash_string'] for h in hashes if h.get('type_name') == full_name), '')


def ros_distro():
    """Return the ROS distribution recorded in a bag: $ROS_DISTRO, else 'jazzy'."""
    return os.environ.get('ROS_DISTRO') or DEFAULT_ROS_DISTRO


def _rmw_time(duration):
    """Return rosbag2's {sec, nsec} of an rclpy Duration (infinite: sec 9223372036)."""
    ns = duration.nanoseconds
    return {'sec': ns // _NS_PER_S, 'nsec': ns % _NS_PER_S}


def qos_profile_node(qos, version=METADATA_VERSION):
    """
    Return one QoS profile as rosbag2 encodes it: a dict in rosbag2's key order.

    qos is an rclpy QoSProfile (e.g. a publisher's ``qos_profile`` from
    ``get_publishers_info_by_topic``). The policies are their enum values below
    metadata version 9 and rmw's names ('keep_last', 'reliable', ...) from 9 on;
    durations are {sec, nsec}.
    """
    def policy(name):
        value = int(getattr(qos, name))
        return value if version < 9 else _POLICY_NAMES[name].get(value, 'unknown')
    return {
        'history': policy('history'),
        'depth': int(qos.depth),
        'reliability': policy('reliability'),
        'durability': policy('durability'),
        'deadline': _rmw_time(qos.deadline),
        'lifespan': _rmw_time(qos.lifespan),
        'liveliness': policy('liveliness'),
        'liveliness_lease_duration': _rmw_time(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def offered_qos_profiles(profiles, version=METADATA_VERSION):
    """Return the YAML text of a channel's ``offered_qos_profiles``: one entry per publisher."""
    return yaml_text([qos_profile_node(q, version) for q in profiles])


def _scalar(value):
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if _PLAIN.match(text) and text.lower() not in _YAML_WORDS:
        return text
    return json.dumps(text)   # a JSON string is a YAML double-quoted scalar


def _lines(node, indent):
    pad = ' ' * indent
    out = []
    if isinstance(node, dict):
        for key, value in node.items():
            if isinstance(value, (dict, list)) and value:
                out.append(f'{pad}{key}:')
                out.extend(_lines(value, indent + 2))
            elif isinstance(value, list):
                out.extend([f'{pad}{key}:', f'{pad}  []'])
            else:
                out.append(f'{pad}{key}: {_scalar(value)}')
    else:
        for item in node:
            if isinstance(item, (dict, list)) and item:
                lines = _lines(item, indent + 2)
                out.append(f'{pad}- {lines[0][indent + 2:]}')
                out.extend(lines[1:])
            else:
                out.append(f'{pad}- {_scalar(item)}')
    return out


def yaml_text(node):
    """
    Return node (dicts, lists, str, int, bool, None) as block YAML in yaml-cpp's layout.

    The layout of the YAML rosbag2 writes (yaml-cpp's emitter): two spaces per
    level, sequences indented under their key, '~' for null, '[]' for an empty
    sequence, strings plain where YAML reads them back as the same string and
    double-quoted otherwise. No final newline.
    """
    if isinstance(node, list) and not node:
        return '[]'
    return '\n'.join(_lines(node, 0))


def message_times(clock, info):
    """
    Return (log time, publish time) in ns for a message received just now.

    log time = clock's now (the receive time, as rosbag2 records it); publish
    time = the DDS source timestamp of rclpy's message info, or the receive time
    where the middleware gives none.
    """
    received = clock.now().nanoseconds
    source = info.get('source_timestamp', 0) if info else 0
    return received, (source or received)


def recording_callback(bag, topic, clock, then=None):
    """
    Return a raw subscription's callback (data, info) that writes each message to bag.

    Log time, publish time and sequence (the publisher's DDS sequence number) as
    :func:`message_times` gives them; then(data, log_time), if given, runs after.
    """
    def on_message(data, info):
        log_time, publish_time = message_times(clock, info)
        bag.write(topic, data, log_time, publish_time, info.get('publication_sequence_number', 0))
        if then is not None:
            then(data, log_time)
    return on_message


class BagWriter:
    """
    One MCAP file with the ROS 2 profile, in the layout of rosbag2's MCAP storage.

    ``add_topic`` declares a topic with its type and its publishers (rclpy's
    ``TopicEndpointInfo`` list, or a callable returning it, asked when the channel
    is written); the channel, with the publishers' ``offered_qos_profiles`` and
    ``topic_type_hash``, is written at the topic's first message, at
    ``write_channels``, or at ``close``. ``write`` takes serialised CDR bytes (a
    raw subscription's message, or ``rclpy.serialization.serialize_message``).
    ``flush`` writes the open chunk so that a process killed later loses nothing
    before it; ``close`` writes the ``rosbag2`` metadata record, then the summary
    and indexes that readers seek with.
    """

    def __init__(self, path, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD,
                 version=METADATA_VERSION, distro=None):
        if not isinstance(version, int) or not 4 <= version <= METADATA_VERSION:
            raise BagError(f'metadata version must be an integer from 4 to {METADATA_VERSION}, '
                           f'got {version!r}')
        directory = os.path.dirname(os.path.abspath(path))
        try:
            os.makedirs(directory, exist_ok=True)
            self._file = open(path, 'wb')
        except OSError as error:
            raise BagError(f'cannot write {path}: {error.strerror}') from None
        self.path = path
        self.version = version
        self.distro = distro or ros_distro()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=compression)
        self._writer.start(profile=Profile.ROS2,
                           library=f'quad_attitude_sim ({LIBRARY_IDENTIFIER})')
        self._schemas = {}     # type name -> schema id
        self._declared = {}    # topic -> (type name, publishers or a callable giving them)
        self._channels = {}    # topic -> (channel id, type name)
        self._topic_metadata = {}   # topic -> (offered QoS profiles, type hash)
        self.counts = {}       # topic -> messages written
        self._first_ns = self._last_ns = None
        self.closed = False
        # rosbag2 writes its metadata when the bag opens and again, complete, at close.
        self._writer.add_metadata('rosbag2', self._metadata_record())

    def add_topic(self, topic, type_name, publishers=()):
        """
        Declare topic with its message type (once); its channel is written later.

        publishers: rclpy ``TopicEndpointInfo`` of the topic's publishers (their
        QoS and type hash go into the channel's metadata), or a callable that
        returns them when the channel is written.
        """
        # 'pkg/Name' and 'pkg/msg/Name' are one type: the schema carries the full name.
        type_name = type_name_of(message_class(type_name))
        if topic in self._declared:
            known = self._declared[topic][0]
            if known != type_name:
                raise BagError(f'{topic} is already recorded as {known}, not {type_name}')
            return
        self._declared[topic] = (type_name, publishers)
        self.counts[topic] = 0

    def _channel(self, topic):
        """Return the channel id of a declared topic, writing schema and channel once."""
        if topic in self._channels:
            return self._channels[topic][0]
        type_name, publishers = self._declared[topic]
        if callable(publishers):
            publishers = publishers()
        # Publishers of another type on the same name are not this channel's.
        publishers = [p for p in publishers if p.topic_type == type_name]
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=SchemaEncoding.ROS2,
                data=message_definition(type_name).encode())
        hashes = [str(p.topic_type_hash) for p in publishers if str(p.topic_type_hash)]
        qos = [p.qos_profile for p in publishers]
        self._topic_metadata[topic] = (qos, hashes[0] if hashes else type_hash(type_name))
        channel = self._writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.CDR,
            schema_id=self._schemas[type_name], metadata={
                # Encoded for the bag's declared version, as rosbag2's own bags of it are.
                'offered_qos_profiles': offered_qos_profiles(qos, self.version),
                'topic_type_hash': self._topic_metadata[topic][1]})
        self._channels[topic] = (channel, type_name)
        return channel

    def write_channels(self):
        """Write the channel of every declared topic that has none yet (publishers asked now)."""
        for topic in self._declared:
            self._channel(topic)

    def write(self, topic, data, log_time, publish_time, sequence=0):
        """Add one serialised message of a declared topic."""
        self._writer.add_message(channel_id=self._channel(topic), log_time=log_time,
                                 data=bytes(data), publish_time=publish_time,
                                 sequence=sequence % _SEQUENCE_MOD)
        self.counts[topic] += 1
        if self._first_ns is None or log_time < self._first_ns:
            self._first_ns = log_time
        if self._last_ns is None or log_time > self._last_ns:
            self._last_ns = log_time

    def serialized_metadata(self):
        """
        Return the bag's metadata YAML as rosbag2 serialises it (``BagMetadata``).

        The topics are those with a channel, with their message counts; below
        version 9 each topic's ``offered_qos_profiles`` is that YAML as one
        string (integer enums), from 9 on a YAML list (rmw's names).
        """
        start = _INFINITE_NS if self._first_ns is None else self._first_ns
        duration = 0 if self._first_ns is None else self._last_ns - self._first_ns
        total = sum(self.counts[t] for t in self._channels)
        topics = []
        for topic, (_, type_name) in sorted(self._channels.items()):
            qos, hash_string = self._topic_metadata[topic]
            profiles = [qos_profile_node(q, self.version) for q in qos]
            topics.append({'topic_metadata': {
                'name': topic, 'type': type_name, 'serialization_format': 'cdr',
                'offered_qos_profiles': (profiles if self.version >= 9
                                         else offered_qos_profiles(qos, self.version)),
                'type_description_hash': hash_string}, 'message_count': self.counts[topic]})
        name = os.path.basename(self.path)
        return yaml_text({
            'version': self.version,
            'storage_identifier': STORAGE_IDENTIFIER,
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': total,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [name],
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': total}],
            'custom_data': None,
            'ros_distro': self.distro,
        })

    def _metadata_record(self):
        return {'serialized_metadata': self.serialized_metadata(), 'ROS_DISTRO': self.distro}

    def flush(self):
        """Write the open chunk and hand everything to the operating system."""
        if not self.closed:
            self._writer.flush()

    def close(self):
        """Write every channel, the rosbag2 metadata, the summary and the indexes."""
        if not self.closed:
            self.closed = True
            self.write_channels()
            self._writer.flush()
            self._writer.add_metadata('rosbag2', self._metadata_record())
            self._writer.finish()
            self._file.close()

    @property
    def message_count(self):
        """Return the number of messages written so far."""
        return sum(self.counts.values())
