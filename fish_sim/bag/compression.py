"""zstd decompression of bag payloads, shared by the recorder's recovery and the analysis."""
from __future__ import annotations

#: Every zstd frame starts with these bytes; a CDR message starts with its encapsulation
#: header (00 00/01 ...), so a message stored with compression mode `message` is recognisable.
ZSTD_MAGIC = b'\x28\xb5\x2f\xfd'


def zstd_decompress(data: bytes) -> bytes:
    """One zstd frame, decompressed (the stdlib module from Python 3.14, else the backport)."""
    try:
        from compression import zstd
    except ImportError:
        from backports import zstd
    return zstd.decompress(data)


def plain(data: bytes) -> bytes:
    """`data` decompressed if it is a zstd frame, else unchanged."""
    return zstd_decompress(data) if data[:4] == ZSTD_MAGIC else data
