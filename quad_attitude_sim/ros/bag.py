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
middleware gives none. Nothing here is imported by the simulator's nodes.
"""

import importlib
import os

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, LIBRARY_IDENTIFIER, Writer
from rosidl_parser.definition import NamespacedType

__all__ = ['BagError', 'BagWriter', 'DELIMITER', 'interface_path', 'message_class',
           'message_definition', 'message_times', 'recording_callback', 'type_name_of']

DELIMITER = '=' * 80
# Bytes of serialised messages per chunk before the chunk is compressed and written.
CHUNK_SIZE = 256 * 1024
# Subscription queue of a recorder: one that falls behind for a moment (a loaded
# machine, a burst of steps) keeps every message instead of the newest few.
RECORD_DEPTH = 1000
_SEQUENCE_MOD = 2 ** 32   # MCAP's sequence field is uint32; DDS counts in int64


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
    One MCAP file with the ROS 2 profile; topics are added as they become known.

    ``write`` takes serialised CDR bytes (a raw subscription's message, or
    ``rclpy.serialization.serialize_message``). ``flush`` writes the open chunk
    so that a process killed later loses nothing before it; ``close`` writes the
    summary and indexes that readers seek with.
    """

    def __init__(self, path, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD):
        directory = os.path.dirname(os.path.abspath(path))
        try:
            os.makedirs(directory, exist_ok=True)
            self._file = open(path, 'wb')
        except OSError as error:
            raise BagError(f'cannot write {path}: {error.strerror}') from None
        self.path = path
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=compression)
        self._writer.start(profile=Profile.ROS2,
                           library=f'quad_attitude_sim ({LIBRARY_IDENTIFIER})')
        self._schemas = {}     # type name -> schema id
        self._channels = {}    # topic -> (channel id, type name)
        self.counts = {}       # topic -> messages written
        self.closed = False

    def add_topic(self, topic, type_name):
        """Register topic with its message type (once); return the channel id."""
        # 'pkg/Name' and 'pkg/msg/Name' are one type: the schema carries the full name.
        type_name = type_name_of(message_class(type_name))
        if topic in self._channels:
            channel, known = self._channels[topic]
            if known != type_name:
                raise BagError(f'{topic} is already recorded as {known}, not {type_name}')
            return channel
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=SchemaEncoding.ROS2,
                data=message_definition(type_name).encode())
        channel = self._writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.CDR,
            schema_id=self._schemas[type_name])
        self._channels[topic] = (channel, type_name)
        self.counts[topic] = 0
        return channel

    def write(self, topic, data, log_time, publish_time, sequence=0):
        """Add one serialised message of a registered topic."""
        self._writer.add_message(channel_id=self._channels[topic][0], log_time=log_time,
                                 data=bytes(data), publish_time=publish_time,
                                 sequence=sequence % _SEQUENCE_MOD)
        self.counts[topic] += 1

    def flush(self):
        """Write the open chunk and hand everything to the operating system."""
        if not self.closed:
            self._writer.flush()

    def close(self):
        """Write the summary (statistics, schemas, channels, chunk and message indexes)."""
        if not self.closed:
            self.closed = True
            self._writer.finish()
            self._file.close()

    @property
    def message_count(self):
        """Return the number of messages written so far."""
        return sum(self.counts.values())
