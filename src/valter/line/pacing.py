"""Pacing: bytes handed to a line no faster than a real 8N1 line would carry them.

At 10 bits per byte (start, 8 data, stop; protocols/val2-alter.md section 1) a byte
takes ``10 / baud`` seconds. A pty or socket carries bytes at once; the emulator paces
what it writes with :class:`OutputLine` so wire time on a pty is as on a real line.
"""

from __future__ import annotations

from collections import deque

from valter.line.base import Line
from valter.protocol.timing import byte_time


class OutputLine:
    """Bytes waiting for the line, in order (a serial line is first in, first out).

    ``paced`` at ``baud``: a byte is handed to the port when its last bit would have
    crossed a real line (10 / baud seconds per byte, back to back while the line is busy),
    so wire time on a pty is as on a real line. Each chunk has a release time: it starts
    no earlier than when it was queued, and a delay fault holds it, and everything after
    it, longer. Bytes the port does not take (nobody reads the pty and its buffer is full)
    are dropped and counted, as on a line with no listener.
    """

    def __init__(self, baud: int, paced: bool) -> None:
        self.byte_s = byte_time(baud) if paced else 0.0
        self._chunks: deque[tuple[float, bytes]] = deque()
        self._cursor = 0.0  # when the last byte handed to the port finished on the line
        self.written = 0
        self.overrun = 0

    @property
    def pending(self) -> int:
        return sum(len(c) for _, c in self._chunks)

    @property
    def handed(self) -> int:
        """Bytes taken off the queue so far: written to the port, or overrun."""
        return self.written + self.overrun

    def free_at(self) -> float:
        """When the line will have carried every byte queued now (s; with nothing queued,
        when the last byte handed to the port finished on the line)."""
        t = self._cursor
        for release, data in self._chunks:
            t = max(t, release) + len(data) * self.byte_s
        return t

    def put(self, data: bytes, release: float) -> None:
        """Queue ``data``; its first byte starts on the line no earlier than ``release``."""
        if data:
            self._chunks.append((release, data))

    def clear(self) -> int:
        """Drop everything queued (the port closed); returns the bytes dropped."""
        dropped = self.pending
        self._chunks.clear()
        return dropped

    def next_time(self) -> float | None:
        """When :meth:`pump` next has a byte to hand over, or None if nothing is queued."""
        if not self._chunks:
            return None
        return max(self._cursor, self._chunks[0][0]) + self.byte_s

    def pump(self, port: Line, now: float) -> None:
        """Hand the port every byte that has crossed the line by ``now``."""
        chunks = self._chunks
        byte_s = self.byte_s
        while chunks:
            release, data = chunks[0]
            start = max(self._cursor, release)
            if byte_s:
                count = min(len(data), int((now - start) / byte_s + 1e-9))
            else:
                count = len(data) if now >= release else 0
            if count <= 0:
                return
            part = data[:count] if count < len(data) else data
            taken = port.write(part)
            self.written += taken
            self.overrun += count - taken
            self._cursor = start + count * byte_s if byte_s else max(self._cursor, release)
            if count < len(data):
                chunks[0] = (release, data[count:])
                return
            chunks.popleft()
