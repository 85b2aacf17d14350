"""A fast single-pass reader of the raw messages of chosen topics in an MCAP file.

rosbags yields each message through generators and a heap merge over chunks (~70-200k msg/s
here); this walks the file once with struct.unpack_from (several times faster) and keeps only
the wanted channels. It needs a complete file (the footer and summary's channel list); for
anything else the caller falls back to rosbags. Format: https://mcap.dev/spec.
"""
from __future__ import annotations

import struct
from pathlib import Path

from fish_sim.bag.compression import zstd_decompress

MAGIC = b'\x89MCAP0\r\n'
_RECORD = struct.Struct('<BQ')  # opcode, content length
_MESSAGE = struct.Struct('<HIQQ')  # channel_id, sequence, log_time, publish_time
_CHUNK = struct.Struct('<QQQI')  # start time, end time, uncompressed size, uncompressed crc
_FOOTER = struct.Struct('<QQI')  # summary_start, summary_offset_start, summary_crc
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')

OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END, OP_FOOTER = 0x04, 0x05, 0x06, 0x0F, 0x02


class ScanError(Exception):
    """The file is not a complete MCAP file this scanner handles (the caller falls back)."""


def _string(buffer: bytes, position: int) -> tuple[str, int]:
    (length,) = _U32.unpack_from(buffer, position)
    start = position + 4
    return bytes(buffer[start:start + length]).decode(), start + length


def _channel(content: bytes) -> tuple[int, str]:
    (channel_id,) = _U16.unpack_from(content, 0)
    topic, _ = _string(content, 4)  # after channel id and schema id
    return channel_id, topic


def _decompress(compression: str, data: bytes) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        return zstd_decompress(data)
    if compression == 'lz4':
        from lz4.frame import decompress
        return decompress(data)
    raise ScanError(f'unsupported chunk compression {compression!r}')


def summary_topics(data: bytes) -> dict[int, str]:
    """channel id -> topic, from the summary section (ScanError if there is none)."""
    if len(data) < 2 * len(MAGIC) + 29 or data[:8] != MAGIC or data[-8:] != MAGIC:
        raise ScanError('no MCAP magic at both ends (truncated?)')
    footer_at = len(data) - 8 - 29
    opcode, _ = _RECORD.unpack_from(data, footer_at)
    if opcode != OP_FOOTER:
        raise ScanError('no MCAP footer')
    summary_start, summary_offset_start, _ = _FOOTER.unpack_from(data, footer_at + 9)
    if summary_start == 0:
        raise ScanError('MCAP file without summary')
    end = summary_offset_start or footer_at
    channels = {}
    position = summary_start
    while position < end:
        opcode, length = _RECORD.unpack_from(data, position)
        if opcode == OP_CHANNEL:
            channel_id, topic = _channel(data[position + 9:position + 9 + length])
            channels[channel_id] = topic
        position += 9 + length
    return channels


def _scan_records(buffer: bytes, start: int, end: int, wanted: set[int], out: dict,
                  chunks: list) -> bool:
    """Messages of `wanted` channels in buffer[start:end] into out; chunks are collected.

    Returns True if a DataEnd record ended the data section.
    """
    position = start
    unpack_record, unpack_message = _RECORD.unpack_from, _MESSAGE.unpack_from
    while position + 9 <= end:
        opcode, length = unpack_record(buffer, position)
        content = position + 9
        position = content + length
        if position > end:
            raise ScanError('record runs past the end of the data (truncated?)')
        if opcode == OP_MESSAGE:
            channel_id, _, log_time, _ = unpack_message(buffer, content)
            if channel_id in wanted:
                out[channel_id].append((log_time, buffer[content + 22:position]))
        elif opcode == OP_CHUNK:
            chunks.append(content)
        elif opcode == OP_DATA_END:
            return True
    return False


def read_topics(path: Path, topics: set[str], decompress_messages: bool = False):
    """{topic: [(log_time [ns], raw CDR bytes)]} of every message on `topics`, in file order.

    decompress_messages: rosbag2's 'message' compression mode (each payload zstd-compressed).
    Raises ScanError for anything but a complete, well-formed MCAP file.
    """
    data = Path(path).read_bytes()
    try:
        channels = summary_topics(data)
        wanted = {channel_id for channel_id, topic in channels.items() if topic in topics}
        out: dict[int, list] = {channel_id: [] for channel_id in wanted}
        chunks: list[int] = []
        if not _scan_records(data, len(MAGIC), len(data) - len(MAGIC), wanted, out, chunks):
            raise ScanError('no DataEnd record')
        for content in chunks:
            _, _, size, _ = _CHUNK.unpack_from(data, content)
            compression, position = _string(data, content + _CHUNK.size)
            (records_length,) = _U64.unpack_from(data, position)
            records = _decompress(compression, data[position + 8:position + 8 + records_length])
            if len(records) != size:
                raise ScanError('chunk does not decompress to its recorded size')
            _scan_records(records, 0, len(records), wanted, out, [])
        result: dict[str, list] = {topic: [] for topic in topics}
        for channel_id in wanted:
            messages = out[channel_id]
            if decompress_messages:
                messages = [(time, _decompress('zstd', raw)) for time, raw in messages]
            result[channels[channel_id]].extend(messages)
    except ScanError:
        raise
    except Exception as error:  # noqa: BLE001 - struct, unicode, zstd and lz4 errors alike
        raise ScanError(f'malformed MCAP: {error}') from None
    return result
