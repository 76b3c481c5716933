# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Reading and writing rosbag2 bags without ROS: MCAP and sqlite3, directories and bare files.

Reading goes by what the storage itself says, not by ``metadata.yaml``: an MCAP file by its
channels and schemas (``mcap``), a ``.db3`` file by its ``topics`` table (sqlite3). So a bag
whose metadata lists topics in another order than the MCAP channels (a known trap, where a
reader lists the messages but yields none) replays all the same, and so do bare ``.mcap`` and
``.db3`` files. Messages come out raw (CDR bytes) with their topic, type and stamp;
:func:`deserialize` turns them into rosbags dataclasses, which the conversions in
``calib_ros.ros.wire.conversions`` read like rclpy messages. Writing uses rosbags' rosbag2 writer:
MCAP storage, zstd chunks, Jazzy type hashes.
"""

from dataclasses import dataclass
import importlib
from pathlib import Path
import sqlite3

from calib_ros.errors import DatasetError


class BagError(DatasetError):
    """A bag that cannot be read: missing, truncated, corrupt or of an unknown kind."""


def qualified(topic: str) -> str:
    """Return ``topic`` fully qualified in the root namespace (``a/b`` -> ``/a/b``)."""
    return topic if topic.startswith('/') else '/' + topic


@dataclass(frozen=True)
class Topic:
    """One topic of a bag: name, type (``pkg/msg/Type``) and the QoS it was offered with."""

    name: str
    msgtype: str
    offered_qos_profiles: str = ''
    message_definition: str = ''


@dataclass(frozen=True)
class RawMessage:
    """One message as stored: topic, receive stamp (ns) and CDR bytes."""

    topic: Topic
    log_time_ns: int
    data: bytes


class BagReader:
    """All messages of a bag in log-time order; ``topics`` lists what it holds."""

    def __init__(self, path):
        self.path = Path(path).expanduser().resolve()
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag')
        self.files = self._storage_files()
        self.topics = {}
        for file in self.files:
            for topic in _file_topics(file):
                self.topics.setdefault(topic.name, topic)

    def _storage_files(self):
        if self.path.is_file():
            if self.path.suffix not in ('.mcap', '.db3'):
                raise BagError(f'{self.path}: expected a .mcap or .db3 file or a rosbag2 '
                               'directory')
            return [self.path]
        files = sorted([*self.path.glob('*.mcap'), *self.path.glob('*.db3')])
        if not files:
            raise BagError(f'{self.path}: a directory without .mcap or .db3 files')
        return files

    def messages(self, topics=None):
        """Yield :class:`RawMessage` in log-time order (files in order), optionally filtered."""
        for file in self.files:
            reader = _read_mcap if file.suffix == '.mcap' else _read_db3
            try:
                for message in reader(file):
                    if topics is None or message.topic.name in topics:
                        yield message
            except BagError:
                raise
            except Exception as err:  # noqa: B902 - a corrupt file fails anywhere inside mcap
                raise BagError(f'{file}: unreadable after some messages: {err!r}') from err


def _file_topics(file):
    if file.suffix == '.mcap':
        from mcap.reader import make_reader
        try:
            with open(file, 'rb') as stream:
                summary = make_reader(stream).get_summary()
        except Exception as err:  # noqa: B902 - mcap raises many kinds on a bad file
            raise BagError(f'{file}: not a readable MCAP file: {err!r}') from err
        if summary is None:
            # No summary section (a truncated recording): scan the messages instead.
            return list({m.topic.name: m.topic for m in _read_mcap(file)}.values())
        return [_mcap_topic(channel, summary.schemas.get(channel.schema_id))
                for channel in summary.channels.values()]
    try:
        with sqlite3.connect(f'file:{file}?mode=ro', uri=True) as db:
            return list(_db3_topics(db).values())
    except sqlite3.Error as err:
        raise BagError(f'{file}: not a readable rosbag2 sqlite3 file: {err}') from err


def _db3_topics(db):
    """Return {topic id: Topic}; bags before Foxy have no offered_qos_profiles column."""
    columns = {row[1] for row in db.execute('PRAGMA table_info(topics)')}
    qos = 'offered_qos_profiles' if 'offered_qos_profiles' in columns else "''"
    return {row[0]: Topic(row[1], row[2], row[3] or '') for row in db.execute(
        f'SELECT id, name, type, {qos} FROM topics')}


def _mcap_topic(channel, schema):
    return Topic(channel.topic, schema.name if schema else '',
                 channel.metadata.get('offered_qos_profiles', ''),
                 schema.data.decode('utf-8', errors='replace') if schema else '')


def _read_mcap(file):
    from mcap.reader import make_reader
    with open(file, 'rb') as stream:
        topics = {}
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            topic = topics.get(channel.id)
            if topic is None:
                topic = topics[channel.id] = _mcap_topic(channel, schema)
            yield RawMessage(topic, message.log_time, bytes(message.data))


def _read_db3(file):
    try:
        db = sqlite3.connect(f'file:{file}?mode=ro', uri=True)
        topics = _db3_topics(db)
        rows = db.execute('SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp')
        for topic_id, stamp, data in rows:
            yield RawMessage(topics[topic_id], int(stamp), bytes(data))
    except sqlite3.Error as err:
        raise BagError(f'{file}: not a readable rosbag2 sqlite3 file: {err}') from err
    finally:
        db.close()


_TYPESTORE = None


def typestore():
    """Return the rosbags typestore of ROS 2 Jazzy (created once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import get_typestore, Stores
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def message_class(msgtype: str):
    """Return the rclpy message class of ``pkg/msg/Type`` (ImportError if not installed)."""
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def deserialize(message: RawMessage):
    """
    Return the message as a rosbags dataclass (fields as in rclpy messages).

    Bytes that the strict rosbags decoder refuses (rclpy's own serializer leaves trailing
    bytes, for one) are decoded by rclpy when the type is installed.
    """
    store = typestore()
    msgtype = message.topic.msgtype
    if msgtype not in store.fielddefs and message.topic.message_definition:
        from rosbags.typesys import get_types_from_msg
        store.register(get_types_from_msg(message.topic.message_definition, msgtype))
    try:
        return store.deserialize_cdr(message.data, msgtype)
    except Exception as strict:  # noqa: B902 - the CDR decoder raises many kinds on bad bytes
        try:
            from rclpy.serialization import deserialize_message
            return deserialize_message(message.data, message_class(msgtype))
        except Exception:  # noqa: B902 - as strict: report the first failure below
            pass
        raise BagError(f'{message.topic.name} at {message.log_time_ns}: cannot decode as '
                       f'{msgtype}: {strict!r}') from strict


def serialize(message, msgtype: str) -> bytes:
    """Return the exact CDR bytes of an rclpy message (what the middleware would send)."""
    store = typestore()
    return bytes(store.serialize_cdr(_to_rosbags(message, msgtype, store), msgtype))


def _to_rosbags(message, msgtype, store):
    """Copy an rclpy message into the rosbags dataclass of ``msgtype``, field by field."""
    import numpy as np
    cls = store.types[msgtype]
    fields = {}
    for name, kind in message.get_fields_and_field_types().items():
        value = getattr(message, name)
        if '/' in kind and not kind.startswith(('sequence<', 'string')):
            fields[name] = _to_rosbags(value, kind.replace('/', '/msg/', 1)
                                       if kind.count('/') == 1 else kind, store)
        elif kind.startswith('sequence<double') or kind.startswith('double['):
            fields[name] = np.asarray(value, dtype=np.float64)
        else:
            fields[name] = list(value) if kind.startswith('sequence<string') else value
    return cls(**fields)


class BagWriter:
    """A rosbag2 bag (directory, MCAP storage, zstd chunks) written with Jazzy type hashes."""

    def __init__(self, path):
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: exists; a bag is never overwritten')
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._connections = {}

    def add_topic(self, name, msgtype, offered_qos_profiles=()):
        """Declare a topic (``pkg/msg/Type``) before writing to it."""
        self._connections[name] = self._writer.add_connection(
            name, msgtype, typestore=typestore(), offered_qos_profiles=offered_qos_profiles)

    def write(self, topic, stamp_ns, data: bytes):
        """Write one serialized (CDR) message at log time ``stamp_ns``."""
        self._writer.write(self._connections[topic], int(stamp_ns), data)

    def close(self):
        """Finish the bag (metadata.yaml and the MCAP summary)."""
        self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
