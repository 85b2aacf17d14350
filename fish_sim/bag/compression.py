"""zstd (de)compression of bag payloads and files, shared by the writer, recovery and reading."""
from __future__ import annotations

import shutil
from pathlib import Path

try:  # the standard library's module from Python 3.14, else its backport (a rosbags dependency)
    from compression import zstd
except ImportError:
    from backports import zstd

#: Every zstd frame starts with these bytes; a CDR message starts with its encapsulation
#: header (00 00/01 ...), so a message stored with compression mode `message` is recognisable.
ZSTD_MAGIC = b'\x28\xb5\x2f\xfd'


def zstd_decompress(data: bytes) -> bytes:
    """One zstd frame, decompressed."""
    return zstd.decompress(data)


def zstd_compress(data: bytes) -> bytes:
    """`data` as one zstd frame (rosbag2's `message` compression mode)."""
    return zstd.compress(data)


def plain(data: bytes) -> bytes:
    """`data` decompressed if it is a zstd frame, else unchanged."""
    return zstd_decompress(data) if data[:4] == ZSTD_MAGIC else data


def compress_file(source: Path, target: Path) -> None:
    """`source` as the zstd file `target` (rosbag2's `file` mode), streamed."""
    with source.open('rb') as infile, zstd.open(target, 'wb') as outfile:
        shutil.copyfileobj(infile, outfile)


def decompress_file(source: Path, target: Path) -> None:
    """The zstd file `source` decompressed into `target`, streamed."""
    with zstd.open(source, 'rb') as infile, target.open('wb') as outfile:
        shutil.copyfileobj(infile, outfile)
