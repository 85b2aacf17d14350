"""`BagWriter`: a rosbag2 directory (MCAP or SQLite3) that stays readable after a crash.

The directory is what rosbag2 Jazzy writes: `<dir>/<dir>.mcap` or `.db3` (fish_sim.bag.storage)
and, on close, metadata.yaml version 9 with `ros_distro: jazzy` (fish_sim.bag.metadata). Type
definitions and RIHS01 hashes come from rosbags' Jazzy type store.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from types import TracebackType

from fish_sim.bag.compression import compress_file, zstd_compress
from fish_sim.bag.metadata import (INFINITE, TopicInfo, bag_information, information_text,
                                   qos_profile, write_metadata)
from fish_sim.bag.storage import McapStorage, Sqlite3Storage, import_mcap_writer
from fish_sim.errors import FishSimError

STORAGES = {'mcap': McapStorage, 'sqlite3': Sqlite3Storage}
COMPRESSION_MODES = ('file', 'message', 'storage')
COMPRESSION_FORMATS = ('zstd',)

#: Offered QoS of a topic whose publishers are unknown: the project's DATA_QOS (reliable,
#: volatile, keep-last 100), with the infinite durations a DDS publisher reports.
DEFAULT_OFFERED_QOS = {
    'history': 'keep_last', 'depth': 100, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': dict(INFINITE), 'lifespan': dict(INFINITE), 'liveliness': 'automatic',
    'liveliness_lease_duration': dict(INFINITE), 'avoid_ros_namespace_conventions': False}


def _message_file(msgtype: str) -> Path | None:
    """share/<pkg>/msg/<Name>.msg of an installed interface package (ament prefixes, venv)."""
    package, _, name = msgtype.split('/')
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in [*prefixes, sys.prefix]:
        candidate = Path(prefix) / 'share' / package / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
    return None


def _nested_type(description) -> str | None:
    """The message type a rosbags field description refers to (through arrays), if any."""
    from rosbags.interfaces import Nodetype

    kind, payload = description
    if kind == Nodetype.NAME:
        return payload
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _nested_type(payload[0])
    return None


class TypeDefinitions:
    """Message definitions and RIHS01 hashes: rosbags' Jazzy store, then installed .msg files."""

    def __init__(self) -> None:
        from rosbags.typesys import Stores, get_typestore

        self._store = get_typestore(Stores.ROS2_JAZZY)

    def definition(self, msgtype: str) -> tuple[str, str]:
        """(message definition text, RIHS01 type hash) of e.g. 'sensor_msgs/msg/JointState'."""
        if msgtype.count('/') != 2:
            raise FishSimError(f'bad message type {msgtype!r} (expected package/msg/Name)')
        self._register(msgtype)
        msgdef, _ = self._store.generate_msgdef(msgtype, ros_version=2)
        return msgdef, self._store.hash_rihs01(msgtype)

    def _register(self, msgtype: str) -> None:
        """Load msgtype and the types it nests that the store lacks from installed .msg files."""
        from rosbags.typesys import get_types_from_msg

        found: dict = {}
        pending = [msgtype]
        while pending:
            name = pending.pop()
            if name in self._store.types or name in found:
                continue
            path = _message_file(name) if name.count('/') == 2 else None
            if path is None:
                used = '' if name == msgtype else f' (a field of {msgtype})'
                raise FishSimError(f'no definition of message type {name}{used}: neither in '
                                   'rosbags\' Jazzy types nor installed')
            types = get_types_from_msg(path.read_text(), name)
            found.update(types)
            pending.extend(nested for _, fields in types.values() for _, description in fields
                           if (nested := _nested_type(description)) is not None)
        if found:
            self._store.register(found)


def _compression(storage: str, mode: str | None, compression_format: str | None) -> str:
    """The compression mode ('' for none), checked like ros2 bag record."""
    if mode in (None, '', 'none'):
        if compression_format not in (None, '', 'none'):
            raise FishSimError('--compression-format needs a --compression-mode')
        return ''
    if mode not in COMPRESSION_MODES:
        raise FishSimError(f'unknown compression mode {mode!r} '
                           f'(choose from {", ".join(COMPRESSION_MODES)})')
    if compression_format not in COMPRESSION_FORMATS:
        raise FishSimError(f'compression mode {mode} needs --compression-format zstd, '
                           f'got {compression_format!r}')
    if mode == 'storage' and storage != 'mcap':
        raise FishSimError('compression mode storage works with MCAP only (use file or '
                           'message with sqlite3)')
    return mode


class BagWriter:
    """A new rosbag2 directory, version 9, as rosbag2 Jazzy writes it.

    Data older than `flush_period` seconds is on disk (MCAP: the pending chunk is closed and
    flushed; SQLite3: the transaction is committed), so a killed process loses at most that
    much and `fishsim record --recover` restores the rest. `close()` writes metadata.yaml.
    """

    def __init__(self, path, storage: str = 'mcap', compression_mode: str | None = None,
                 compression_format: str | None = None, flush_period: float | None = 1.0) -> None:
        self.path = Path(path)
        if storage not in STORAGES:
            raise FishSimError(f'unknown storage {storage!r} (choose from {", ".join(STORAGES)})')
        self.compression_mode = _compression(storage, compression_mode, compression_format)
        if os.path.lexists(self.path):
            raise FishSimError(f'output {self.path} exists already: not overwriting it')
        if storage == 'mcap':
            import_mcap_writer()  # before anything is created
        self.storage = storage
        self.flush_period = flush_period
        try:
            self.path.mkdir(parents=True)
            file = self.path / f'{self.path.name}{STORAGES[storage].suffix}'
            self._storage = McapStorage(file, self.compression_mode == 'storage') \
                if storage == 'mcap' else Sqlite3Storage(file)
        except (OSError, ValueError) as error:
            raise FishSimError(f'cannot create bag {self.path}: {error}') from None
        self._types = TypeDefinitions()
        self._topics: dict[str, TopicInfo] = {}
        self._first_ns, self._last_ns = 2**63 - 1, 0
        self._last_flush = time.monotonic()
        self._closed = False

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return sum(topic.message_count for topic in self._topics.values())

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {name: topic.message_count for name, topic in self._topics.items()}

    def has_topic(self, topic: str) -> bool:
        return topic in self._topics

    def add_topic(self, topic: str, msgtype: str, offered_qos: list | None = None, *,
                  msgdef: str | None = None, type_hash: str | None = None,
                  encoding: str | None = None) -> None:
        """Declare a topic before writing to it (a topic without messages stays in the bag).

        offered_qos: the publishers' QoS (rclpy QoSProfiles or rosbag2 QoS dicts), one per
        publisher, stored as rosbag2's offered_qos_profiles; None -> DEFAULT_OFFERED_QOS.
        msgdef and type_hash default to the installed definition of msgtype; a given msgdef of
        a type that is not installed gets an empty hash (rosbag2 allows it). encoding of msgdef:
        'ros2msg' or 'ros2idl' (default: from its text).
        """
        if self._closed:
            raise FishSimError(f'bag {self.path} is closed')
        if topic in self._topics:
            raise FishSimError(f'topic {topic} was added to {self.path} already')
        if msgdef is None or type_hash is None:
            try:
                known_msgdef, known_hash = self._types.definition(msgtype)
            except FishSimError:
                if msgdef is None:
                    raise
                known_msgdef, known_hash = msgdef, ''
            msgdef = msgdef if msgdef is not None else known_msgdef
            type_hash = type_hash if type_hash is not None else known_hash
        if encoding is None:
            encoding = 'ros2idl' if msgdef.startswith('=' * 80 + '\nIDL: ') else 'ros2msg'
        profiles = [qos_profile(p) for p in offered_qos] if offered_qos else [
            dict(DEFAULT_OFFERED_QOS)]
        info = TopicInfo(topic, msgtype, profiles, type_hash, 0, msgdef, encoding)
        self._storage.add_topic(info)
        self._topics[topic] = info

    def write(self, topic: str, timestamp_ns: int, raw: bytes) -> None:
        """One serialized (CDR) message, stamped `timestamp_ns` [ns since the epoch]."""
        info = self._topics.get(topic)
        if info is None:
            raise FishSimError(f'topic {topic} was not added to {self.path}')
        if self._closed:
            raise FishSimError(f'bag {self.path} is closed')
        self._storage.write(topic, timestamp_ns,
                            zstd_compress(raw) if self.compression_mode == 'message' else raw)
        info.message_count += 1
        self._first_ns = min(self._first_ns, timestamp_ns)
        self._last_ns = max(self._last_ns, timestamp_ns)
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """`flush()` when the last one is `flush_period` old (call it from a timer too)."""
        if self.flush_period and time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        """Put everything written so far on disk, where a recovery can find it."""
        self._last_flush = time.monotonic()
        if not self._closed:
            self._storage.flush()

    def close(self) -> None:
        """Finish the storage file and write metadata.yaml; a second call does nothing."""
        if self._closed:
            return
        self._closed = True
        file = self._storage.path
        mode = self.compression_mode
        name = file.name + '.zstd' if mode == 'file' else file.name
        information = bag_information(
            self.storage, [name], list(self._topics.values()), self._first_ns, self._last_ns,
            compression_mode=mode if mode in ('file', 'message') else '',
            compression_format='zstd' if mode in ('file', 'message') else '')
        self._storage.close(information_text(information))
        if mode == 'file':
            compress_file(file, file.with_name(name))
            file.unlink()
        write_metadata(self.path, information)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        # Close even after an error: what was written is valid and worth keeping.
        self.close()
