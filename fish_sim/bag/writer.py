"""`BagWriter`: a rosbag2 directory (MCAP or SQLite3) that stays readable after a crash."""
from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path
from types import TracebackType

from rosbags.interfaces import (Connection, Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from fish_sim.errors import FishSimError

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
COMPRESSION_MODES = {'file': CompressionMode.FILE, 'message': CompressionMode.MESSAGE,
                     'storage': CompressionMode.STORAGE}
COMPRESSION_FORMATS = {'zstd': CompressionFormat.ZSTD}

#: What DDS reports for an infinite deadline/lifespan/lease (2**63 - 1 ns), as rosbag2 writes it.
INFINITE = QosTime(9223372036, 854775807)

#: Offered QoS of a topic whose publishers are unknown: the project's DATA_QOS (reliable,
#: volatile, keep-last 100), with the infinite durations a DDS publisher reports.
DEFAULT_OFFERED_QOS = Qos(QosHistory.KEEP_LAST, 100, QosReliability.RELIABLE,
                          QosDurability.VOLATILE, INFINITE, INFINITE, QosLiveliness.AUTOMATIC,
                          INFINITE, False)

_UNKNOWN_TYPE = re.compile(r"Type '([^']+)' is unknown")


def _qos_time(duration) -> QosTime:
    nanoseconds = duration.nanoseconds
    if nanoseconds <= 0 or nanoseconds >= 2**63 - 1:  # 0 is the RMW default: infinite
        return INFINITE
    return QosTime(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)


def to_rosbags_qos(profile) -> Qos:
    """An rclpy QoSProfile (e.g. of `get_publishers_info_by_topic`) as rosbags' Qos.

    rclpy's policy enums carry the rmw values, and so do rosbags' (both mirror rmw_qos_*_t).
    A remote publisher's history is unknown and its depth 0: kept as is, like ros2 bag record.
    """
    if isinstance(profile, Qos):
        return profile
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _qos_time(profile.deadline), _qos_time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)),
               _qos_time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def _message_file(msgtype: str) -> Path | None:
    """share/<pkg>/msg/<Name>.msg of an installed interface package (ament prefixes, venv)."""
    package, _, name = msgtype.split('/')
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in [*prefixes, sys.prefix]:
        candidate = Path(prefix) / 'share' / package / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
    return None


class TypeDefinitions:
    """Message definitions and RIHS01 hashes: rosbags' Jazzy store, then installed .msg files."""

    def __init__(self) -> None:
        self._store = get_typestore(Stores.ROS2_JAZZY)

    def definition(self, msgtype: str) -> tuple[str, str]:
        """(message definition text, RIHS01 type hash) of e.g. 'sensor_msgs/msg/JointState'."""
        if msgtype.count('/') != 2:
            raise FishSimError(f'bad message type {msgtype!r} (expected package/msg/Name)')
        for _ in range(100):  # one more unknown nested type per round
            try:
                msgdef, _ = self._store.generate_msgdef(msgtype, ros_version=2)
                return msgdef, self._store.hash_rihs01(msgtype)
            except TypesysError as error:
                missing = _UNKNOWN_TYPE.search(str(error))
                path = _message_file(missing.group(1)) if missing else None
                if path is None:
                    raise FishSimError(
                        f'no definition of message type {msgtype}: {error}') from None
                self._store.register(get_types_from_msg(path.read_text(), missing.group(1)))
        raise FishSimError(f'no definition of message type {msgtype}: too deeply nested')


class BagWriter:
    """A new rosbag2 directory, version 9, written by rosbags' Writer.

    Data older than `flush_period` seconds is on disk (MCAP: the pending chunk is closed and
    flushed; SQLite3: the transaction is committed), so a killed process loses at most that
    much and `fishsim record --recover` restores the rest. `close()` writes metadata.yaml.
    """

    def __init__(self, path, storage: str = 'mcap', compression_mode: str | None = None,
                 compression_format: str | None = None, flush_period: float | None = 1.0) -> None:
        self.path = Path(path)
        if storage not in STORAGES:
            raise FishSimError(f'unknown storage {storage!r} (choose from {", ".join(STORAGES)})')
        if compression_mode in (None, '', 'none'):
            if compression_format not in (None, '', 'none'):
                raise FishSimError('--compression-format needs a --compression-mode')
            mode = CompressionMode.NONE
        else:
            if compression_mode not in COMPRESSION_MODES:
                raise FishSimError(f'unknown compression mode {compression_mode!r} '
                                   f'(choose from {", ".join(COMPRESSION_MODES)})')
            if compression_format not in COMPRESSION_FORMATS:
                raise FishSimError(f'compression mode {compression_mode} needs '
                                   f'--compression-format zstd, got {compression_format!r}')
            mode = COMPRESSION_MODES[compression_mode]
        if mode == CompressionMode.STORAGE and storage != 'mcap':
            raise FishSimError('compression mode storage works with MCAP only (use file or '
                               'message with sqlite3)')
        if os.path.lexists(self.path):
            raise FishSimError(f'output {self.path} exists already: not overwriting it')
        self.storage = storage
        self.flush_period = flush_period
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        if mode != CompressionMode.NONE:
            self._writer.set_compression(mode, COMPRESSION_FORMATS[compression_format])
        try:
            self._writer.open()
        except (WriterError, OSError) as error:
            raise FishSimError(f'cannot create bag {self.path}: {error}') from None
        self._types = TypeDefinitions()
        self._connections: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self._last_flush = time.monotonic()
        self._closed = False

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return sum(self._counts.values())

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return dict(self._counts)

    def has_topic(self, topic: str) -> bool:
        return topic in self._connections

    def add_topic(self, topic: str, msgtype: str, offered_qos: list | None = None, *,
                  msgdef: str | None = None, type_hash: str | None = None) -> None:
        """Declare a topic before writing to it.

        offered_qos: the publishers' QoS (rclpy QoSProfile or rosbags Qos), one per publisher,
        stored as rosbag2's offered_qos_profiles; None -> DEFAULT_OFFERED_QOS. msgdef and
        type_hash default to the installed definition of msgtype.
        """
        if self._closed:
            raise FishSimError(f'bag {self.path} is closed')
        if topic in self._connections:
            raise FishSimError(f'topic {topic} was added to {self.path} already')
        if msgdef is None or type_hash is None:
            known_msgdef, known_hash = self._types.definition(msgtype)
            msgdef = msgdef or known_msgdef
            type_hash = type_hash or known_hash
        profiles = [to_rosbags_qos(p) for p in offered_qos] if offered_qos else [
            DEFAULT_OFFERED_QOS]
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=type_hash, offered_qos_profiles=profiles)
        self._counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, raw: bytes) -> None:
        """One serialized (CDR) message, stamped `timestamp_ns` [ns since the epoch]."""
        connection = self._connections.get(topic)
        if connection is None:
            raise FishSimError(f'topic {topic} was not added to {self.path}')
        if self._closed:
            raise FishSimError(f'bag {self.path} is closed')
        self._writer.write(connection, timestamp_ns, raw)
        self._counts[topic] += 1
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """`flush()` when the last one is `flush_period` old (call it from a timer too)."""
        if self.flush_period and time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        """Put everything written so far on disk, where a recovery can find it."""
        self._last_flush = time.monotonic()
        storage = self._writer.storage
        if self._closed or storage is None:
            return
        if self.storage == 'mcap':
            # rosbags keeps the current chunk (up to 1 MiB) in memory: close it early.
            if storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()
        else:
            storage.conn.commit()

    def close(self) -> None:
        """Finish the storage file and write metadata.yaml; a second call does nothing."""
        if self._closed:
            return
        self._closed = True
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        # Close even after an error: what was written is valid and worth keeping.
        self.close()
