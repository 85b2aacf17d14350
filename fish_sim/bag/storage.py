"""The storage file of a bag, written as rosbag2 Jazzy's plugins write it: MCAP or SQLite3.

MCAP goes through the `mcap` library's public Writer, SQLite3 through the standard library's
sqlite3 with rosbag2's schema (version 4). Both can put everything written so far on disk at
any moment (`flush`), which rosbags' Writer cannot do through its public API, and both store
each topic's type hash and offered QoS where rosbag2 Jazzy does.
"""
from __future__ import annotations

import sqlite3
from pathlib import Path

from fish_sim.bag.metadata import (ROS_DISTRO, SERIALIZATION_FORMAT, VERSION, TopicInfo,
                                   dump_qos)
from fish_sim.errors import FishSimError

#: rosbag2_storage_mcap's default chunk size (the MCAP C++ library's, 768 KiB).
MCAP_CHUNK_SIZE = 768 * 1024

#: rosbag2_storage_sqlite3's schema, version 4 (Jazzy), table by table.
SQLITE_SCHEMA_VERSION = 4
SQLITE_SCHEMA = """
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL,
                      metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                    serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
                    type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
                                 encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL,
                                 type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                      timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
"""


def import_mcap_writer():
    """mcap.writer, or FishSimError if the package is missing (one line for the CLI)."""
    try:
        from mcap import writer
    except ImportError:
        raise FishSimError('MCAP storage needs the mcap package: '
                           'pip install -r requirements.txt') from None
    return writer


class McapStorage:
    """`<dir>/<dir>.mcap`: chunked, zstd chunks with `chunk_compression`, profile ros2."""

    suffix = '.mcap'

    def __init__(self, path: Path, chunk_compression: bool = False) -> None:
        writer = import_mcap_writer()
        compression = writer.CompressionType.ZSTD if chunk_compression \
            else writer.CompressionType.NONE
        self.path = path
        self._stream = path.open('xb')
        self._writer = writer.Writer(self._stream, chunk_size=MCAP_CHUNK_SIZE,
                                     compression=compression)
        self._writer.start(profile='ros2', library=f'fish_sim, {writer.LIBRARY_IDENTIFIER}')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def add_topic(self, topic: TopicInfo) -> None:
        schema = self._schemas.get(topic.msgtype)
        if schema is None:
            schema = self._writer.register_schema(topic.msgtype, topic.encoding,
                                                  (topic.msgdef or '').encode())
            self._schemas[topic.msgtype] = schema
        # The two keys rosbag2_storage_mcap (Jazzy) writes into each channel's metadata.
        self._channels[topic.name] = self._writer.register_channel(
            topic.name, SERIALIZATION_FORMAT, schema,
            {'offered_qos_profiles': dump_qos(topic.offered_qos),
             'topic_type_hash': topic.type_hash})

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self._writer.add_message(self._channels[topic], log_time=timestamp_ns, data=data,
                                 publish_time=timestamp_ns)

    def flush(self) -> None:
        """Close the pending chunk and hand it to the OS: a killed process keeps it."""
        self._writer.flush()

    def close(self, information_text: str) -> None:
        """Write the rosbag2 metadata record, the summary and the footer."""
        self._writer.add_metadata('rosbag2', {'serialized_metadata': information_text})
        self._writer.finish()
        self._stream.close()


class Sqlite3Storage:
    """`<dir>/<dir>.db3` with rosbag2's tables; each `flush` commits a transaction."""

    suffix = '.db3'

    def __init__(self, path: Path) -> None:
        self.path = path
        if path.exists():
            raise FishSimError(f'{path} exists already: not overwriting it')
        self._connection = sqlite3.connect(path)
        self._connection.executescript(SQLITE_SCHEMA)
        self._connection.execute('INSERT INTO schema (schema_version, ros_distro) VALUES (?, ?)',
                                 (SQLITE_SCHEMA_VERSION, ROS_DISTRO))
        self._connection.commit()  # the tables exist on disk before the first message
        self._topic_ids: dict[str, int] = {}
        self._definitions: set[str] = set()

    def add_topic(self, topic: TopicInfo) -> None:
        cursor = self._connection.execute(
            'INSERT INTO topics (name, type, serialization_format, offered_qos_profiles, '
            'type_description_hash) VALUES (?, ?, ?, ?, ?)',
            (topic.name, topic.msgtype, SERIALIZATION_FORMAT, dump_qos(topic.offered_qos),
             topic.type_hash))
        self._topic_ids[topic.name] = cursor.lastrowid
        if topic.msgtype not in self._definitions:
            self._definitions.add(topic.msgtype)
            self._connection.execute(
                'INSERT INTO message_definitions (topic_type, encoding, '
                'encoded_message_definition, type_description_hash) VALUES (?, ?, ?, ?)',
                (topic.msgtype, topic.encoding, topic.msgdef or '', topic.type_hash))

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self._connection.execute(
            'INSERT INTO messages (timestamp, topic_id, data) VALUES (?, ?, ?)',
            (timestamp_ns, self._topic_ids[topic], data))

    def flush(self) -> None:
        """Commit: the rows are in the file; a killed process's hot journal rolls back the rest."""
        self._connection.commit()

    def close(self, information_text: str) -> None:
        self._connection.execute(
            'INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)',
            (VERSION, information_text))
        self._connection.commit()
        self._connection.close()
