"""CRC-16 of DDCMP: polynomial x^16 + x^15 + x^2 + 1, bit-reflected (0xA001), initial value 0.

This is the CRC DDCMP V4.1 calls BCC (also known as CRC-16/ARC). It is sent low byte first,
so a block followed by its CRC checks to 0. Check value: ``crc16(b"123456789") == 0xBB3D``.
"""

from __future__ import annotations

#: the names the package :mod:`valter.protocol` re-exports
__all__ = ["crc16"]


def _table() -> tuple[int, ...]:
    rows = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        rows.append(crc)
    return tuple(rows)


TABLE = _table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16 of ``data`` continuing from ``crc`` (0 for a new block)."""
    table = TABLE
    for byte in data:
        crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]
    return crc


def with_crc(block: bytes) -> bytes:
    """``block`` followed by its CRC-16, low byte first."""
    crc = crc16(block)
    return block + bytes((crc & 0xFF, crc >> 8))
