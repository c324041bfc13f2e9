"""A file for mcap's Writer that always ends in a valid MCAP footer.

A recording whose writer is killed (SIGKILL, power loss) ends wherever the last write
stopped. valter's own reader (:mod:`.reader`) reads such a file linearly, but the mcap
library's plain ``make_reader(f).iter_messages()`` on a seekable file first reads the
footer from the file's last 28 bytes, and finds garbage (RecordLengthLimitExceeded).

:class:`FooterTailFile` buffers what the Writer writes and, at every flush, writes it and
a provisional Footer record (no summary: ``summary_start = 0``) plus the closing magic in
one ``pwrite`` at the end of the data written so far; the next flush overwrites that
provisional tail. So between flushes the file on disk is a complete MCAP file without a
summary, which mcap's reader reads linearly (its documented fallback when a file has no
summary), holding every message up to the last flush. On :meth:`close` the Writer's own
summary and footer replace the provisional one.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

#: MCAP magic and a Footer record (opcode 0x02, length 20) with no summary, no CRC
MAGIC = b"\x89MCAP0\r\n"
PROVISIONAL_TAIL = struct.pack("<BQQQI", 0x02, 20, 0, 0, 0) + MAGIC


class FooterTailFile:
    """The write side of a file, as mcap's Writer uses it (``write``, ``tell``,
    ``flush``, ``close``), ending in :data:`PROVISIONAL_TAIL` after every flush."""

    def __init__(self, path: str | Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._written = 0  # bytes of real data on disk
        self._buffer = bytearray()
        self.closed = False

    def write(self, data: bytes) -> int:
        self._buffer += data
        return len(data)

    def tell(self) -> int:
        return self._written + len(self._buffer)

    def seekable(self) -> bool:
        return False

    def flush(self) -> None:
        """Write the buffered data followed by the provisional tail, in one write; nothing
        when nothing is buffered (the tail on disk is still the right one: mcap's Writer
        flushes three times per chunk it closes, twice with nothing new)."""
        if self.closed or not self._buffer:
            return
        out = bytes(self._buffer) + PROVISIONAL_TAIL
        done = 0
        while done < len(out):
            done += os.pwrite(self._fd, out[done:], self._written + done)
        self._written += len(self._buffer)
        self._buffer.clear()

    def close(self) -> None:
        """Write what is buffered (the Writer's summary and footer) without a provisional
        tail and close the file at exactly the data's length."""
        if self.closed:
            return
        out = bytes(self._buffer)
        done = 0
        while done < len(out):
            done += os.pwrite(self._fd, out[done:], self._written + done)
        self._written += len(out)
        self._buffer.clear()
        os.ftruncate(self._fd, self._written)
        os.close(self._fd)
        self.closed = True
