"""`fishsim record --recover DIR`: rewrite a killed recorder's bag (no metadata.yaml) whole."""
from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path
from typing import Iterator, NamedTuple

from rosbags.rosbag2 import Reader
from rosbags.rosbag2.metadata import parse_qos

from fish_sim.bag.compression import plain
from fish_sim.bag.writer import BagWriter
from fish_sim.errors import FishSimError


class RecoveredTopic(NamedTuple):
    msgtype: str
    msgdef: str | None
    type_hash: str | None
    offered_qos: list


def mcap_messages(path: Path, topics: dict[str, RecoveredTopic]) -> Iterator[tuple]:
    """(topic, log time, data) of every complete chunk; the torn tail is where reading stops."""
    # Imported here: only recovery needs the mcap package, every other command runs without it.
    try:
        from mcap.reader import NonSeekingReader
    except ImportError:
        raise FishSimError('recovering an MCAP bag needs the mcap package: '
                           'pip install -r requirements.txt') from None

    with path.open('rb') as stream:
        messages = NonSeekingReader(stream).iter_messages(log_time_order=False)
        while True:
            try:
                schema, channel, message = next(messages)
            except StopIteration:
                return
            except Exception:  # noqa: BLE001 - any parse failure is the torn end of the file
                return
            if channel.topic not in topics:
                qos_text = channel.metadata.get('offered_qos_profiles', '')
                topics[channel.topic] = RecoveredTopic(
                    schema.name, schema.data.decode() if schema.encoding == 'ros2msg' else None,
                    None, parse_qos(qos_text) if qos_text else [])
            yield channel.topic, message.log_time, plain(message.data)


def sqlite_messages(path: Path, topics: dict[str, RecoveredTopic]) -> Iterator[tuple]:
    """(topic, timestamp, data) of every committed row; SQLite rolls the rest back on open."""
    connection = sqlite3.connect(f'file:{path}', uri=True)
    try:
        definitions = {row[0]: (row[1], row[2]) for row in connection.execute(
            'SELECT topic_type, encoded_message_definition, type_description_hash '
            'FROM message_definitions')}
        names = {}
        for topic_id, name, msgtype, qos_text, type_hash in connection.execute(
                'SELECT id, name, type, offered_qos_profiles, type_description_hash FROM topics'):
            msgdef = definitions.get(msgtype, (None, None))[0]
            topics[name] = RecoveredTopic(msgtype, msgdef, type_hash or None,
                                          parse_qos(qos_text) if qos_text else [])
            names[topic_id] = name
        for topic_id, timestamp, data in connection.execute(
                'SELECT topic_id, timestamp, data FROM messages ORDER BY id'):
            yield names[topic_id], timestamp, plain(bytes(data))
    except sqlite3.DatabaseError as error:
        raise FishSimError(f'cannot read {path}: {error}') from None
    finally:
        connection.close()


def _storage_file(bag: Path) -> tuple[Path, str]:
    files = [(p, 'mcap') for p in bag.glob('*.mcap')] + [(p, 'sqlite3') for p in bag.glob('*.db3')]
    if len(files) != 1:
        found = ', '.join(p.name for p, _ in files) or 'none'
        raise FishSimError(f'{bag} must hold exactly one .mcap or .db3 file (found: {found})')
    return files[0]


def recover(bag, compression_mode: str | None = None,
            compression_format: str | None = None) -> int:
    """Rewrite the readable part of `bag` as a complete bag in place; returns its message count.

    The damaged storage file is kept beside it as `<name>.damaged` until the user deletes it.
    """
    bag = Path(bag)
    if not bag.is_dir():
        raise FishSimError(f'{bag} is not a bag directory')
    if (bag / 'metadata.yaml').exists():
        raise FishSimError(f'{bag} has a metadata.yaml: it is complete, nothing to recover')
    source, storage = _storage_file(bag)
    work = bag.parent / f'.{bag.name}.recovering'
    if work.exists():
        shutil.rmtree(work)  # left by an interrupted recovery: nothing of the user's in it
    work.mkdir()
    try:
        # Read a copy: opening the damaged SQLite file would roll its hot journal back in place.
        copy = work / source.name
        shutil.copy2(source, copy)
        journal = source.with_name(source.name + '-journal')
        if journal.exists():
            shutil.copy2(journal, work / journal.name)
        topics: dict[str, RecoveredTopic] = {}
        reader = mcap_messages if storage == 'mcap' else sqlite_messages
        rebuilt_path = work / bag.name
        with BagWriter(rebuilt_path, storage, compression_mode, compression_format,
                       flush_period=None) as rebuilt:
            for topic, timestamp, data in reader(copy, topics):
                if not rebuilt.has_topic(topic):
                    info = topics[topic]
                    rebuilt.add_topic(topic, info.msgtype, info.offered_qos or None,
                                      msgdef=info.msgdef, type_hash=info.type_hash)
                rebuilt.write(topic, timestamp, data)
            count = rebuilt.message_count
        with Reader(rebuilt_path) as check:
            if check.message_count != count:
                raise FishSimError(f'recovered {count} messages but the rewritten bag holds '
                                   f'{check.message_count}: {bag} left as it was')
        source.rename(source.with_name(source.name + '.damaged'))
        if journal.exists():
            journal.rename(journal.with_name(journal.name + '.damaged'))
        for item in rebuilt_path.iterdir():
            item.rename(bag / item.name)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return count
