"""The suite's end of the serial line: open, pace what it writes, time what it reads.

Both directions are held to the wire time of 8N1 at the configured rate (10 bits per
byte, protocols/val2-alter.md PHY rules), so a check judges what a real line would carry:

- **sent**: a frame queued at ``t`` starts when the line is free (``max(t, end of the
  previous frame)``) and each byte is handed to the port when its last bit would have
  crossed the line. :meth:`Line.send` returns the time the frame's last byte is on the
  line (seconds, ``time.monotonic``).
- **received**: byte *i* of a read is stamped ``max(read time, stamp of byte i-1 + byte
  time)``: a peer that writes a frame at once (an unpaced pty) is judged as if its bytes
  had crossed the line one after another, a paced peer is judged by when they came.

Every received frame (or framing error) comes out of :meth:`Line.poll` as an
:class:`Rx` with the line times of its first and last byte.
"""

from __future__ import annotations

import select
import time
from collections import deque
from dataclasses import dataclass
from itertools import islice
from pathlib import Path

from valter.line import LineError, PtyLine, open_line
from valter.protocol.ddcmp import (
    ControlFrame,
    DataFrame,
    FrameError,
    Framer,
    MaintenanceFrame,
)
from valter.protocol.timing import byte_time

__all__ = ["Line", "LineError", "Rx", "Tx"]

HISTORY = 70_000  # received byte stamps kept (more than the longest frame, 16393 bytes)


@dataclass(frozen=True, slots=True)
class Rx:
    """A received frame or framing error, with the line times (s) of its first and last
    byte."""

    item: DataFrame | ControlFrame | MaintenanceFrame | FrameError
    first: float
    last: float
    #: when the first byte was read, and when the run of back-to-back stamps it belongs to
    #: began (a read that found the modelled line idle): ``first - read`` is how long the
    #: model held it behind bytes read with or before it, the suite's own doing when that
    #: run began with a read after this process stalled
    read: float = 0.0
    chain: float = 0.0


@dataclass(slots=True)
class Tx:
    """A frame handed to :meth:`Line.send`: ``planned``, when its last byte is due on the
    line; ``done``, when that byte was actually handed to the port (None until then; later
    than planned when this process did not run in time)."""

    planned: float
    done: float | None = None

    @property
    def last(self) -> float:
        """When the last byte was (or will be) on the line, whichever is later."""
        return self.planned if self.done is None else max(self.done, self.planned)


class Line:
    """The paced, time-stamped line over a :mod:`valter.line` port. ``port`` is a line URL
    (a device path, ``socket://``, ``rfc2217://``, ``pty://LINK``; a malformed one is a
    ValueError, one that cannot be opened a :class:`LineError`); ``pty_link`` instead
    creates a pty and points a symlink at it for the device under test. ``paced`` False
    writes at once and stamps reads as they come (a fast link)."""

    def __init__(
        self,
        baud: int,
        *,
        port: str | None = None,
        pty_link: Path | None = None,
        paced: bool = True,
        max_data: int = 512,
    ) -> None:
        if (port is None) == (pty_link is None):
            raise ValueError("give exactly one of port and pty_link")
        self.baud = baud
        self.byte_s = byte_time(baud) if paced else 0.0
        self.port = PtyLine(pty_link) if pty_link is not None else open_line(port, baud)  # type: ignore[arg-type]
        self.path = self.port.path
        self.framer = Framer(max_data=max_data)
        self._tx: deque[tuple[float, bytes, Tx]] = deque()  # (start, bytes, frame) to write
        self._tx_cursor = 0.0  # when the last queued byte is off the line
        self._stamps: deque[tuple[float, float, float]] = deque(maxlen=HISTORY)  # Rx times
        self._last_stamp = self._chain = 0.0
        #: (bytes after the first piece, read time of the last piece - of the first) of
        #: frames read in pieces: how fast a paced device really sends (:meth:`device_baud`)
        self.spans: deque[tuple[int, float]] = deque(maxlen=200)
        self.frames = self.frame_errors = 0
        self.sent_bytes = 0
        self.received_bytes = 0

    @staticmethod
    def now() -> float:
        return time.monotonic()

    # --- sending -------------------------------------------------------------------------

    def send(self, data: bytes, now: float | None = None) -> Tx:
        """Queue ``data``; returns its :class:`Tx` (when its last byte is on the line)."""
        now = self.now() if now is None else now
        start = max(now, self._tx_cursor)
        self._tx_cursor = start + len(data) * self.byte_s
        tx = Tx(self._tx_cursor)
        self._tx.append((start, bytes(data), tx))
        self._pump_tx(self.now())
        return tx

    @property
    def free_at(self) -> float:
        """When the last byte queued so far is off the line (s; in the past: idle)."""
        return self._tx_cursor

    def _pump_tx(self, now: float) -> None:
        tx, byte_s = self._tx, self.byte_s
        while tx:
            start, data, frame = tx[0]
            count = len(data) if not byte_s else min(len(data), int((now - start) / byte_s + 1e-9))
            if count <= 0:
                return
            taken = self.port.write(data[:count])
            self.sent_bytes += taken
            if taken < len(data):
                tx[0] = (start + taken * byte_s, data[taken:], frame)
                return
            frame.done = self.now()
            tx.popleft()

    def _next_tx(self) -> float | None:
        if not self._tx:
            return None
        start, _, _ = self._tx[0]
        return start + self.byte_s

    # --- receiving -----------------------------------------------------------------------

    def poll(self, timeout: float) -> list[Rx]:
        """Wait up to ``timeout`` s for bytes (writing paced bytes meanwhile); returns the
        frames and framing errors completed."""
        end = self.now() + max(0.0, timeout)
        out: list[Rx] = []
        fd = self.port.fileno()
        while True:
            now = self.now()
            self._pump_tx(now)
            wait = end - now
            nxt = self._next_tx()
            if nxt is not None:
                wait = min(wait, nxt - now)
            wait = max(0.0, wait)
            if fd is not None:
                ready, _, _ = select.select([fd], [], [], wait)
                data = self.port.read() if ready else b""
            else:
                data = self.port.read()
                if not data and wait > 0:
                    time.sleep(min(wait, 0.001))
            if data:
                out += self._received(data, self.now())
                self._pump_tx(self.now())
                return out
            if self.now() >= end:
                return out

    def _received(self, data: bytes, t_read: float) -> list[Rx]:
        out: list[Rx] = []
        stamps, byte_s = self._stamps, self.byte_s
        framer = self.framer
        self.received_bytes += len(data)
        for i in range(len(data)):
            if t_read >= self._last_stamp + byte_s:
                self._chain = t_read
            stamp = max(t_read, self._last_stamp + byte_s)
            self._last_stamp = stamp
            stamps.append((stamp, t_read, self._chain))
            for item in framer.feed(data[i : i + 1]):
                first, read, chain = self._first(item)
                out.append(Rx(item, first, stamp, read, chain))
                if isinstance(item, FrameError):
                    self.frame_errors += 1
                    continue
                self.frames += 1
                if t_read > read:  # read in pieces: the bytes after the first piece
                    length = self._length(item)
                    later = sum(r > read for _, r, _ in islice(reversed(stamps), length))
                    self.spans.append((later, t_read - read))
        return out

    @staticmethod
    def _length(item: object) -> int:
        if isinstance(item, ControlFrame):
            return 8
        if isinstance(item, DataFrame | MaintenanceFrame):
            return 10 + len(item.data)
        return 1

    def _first(self, item: object) -> tuple[float, float, float]:
        stamps = self._stamps
        return stamps[max(0, len(stamps) - self._length(item))]

    def device_baud(self) -> float | None:
        """The rate the device's frames really arrive at (baud, 10 bits a byte), from the
        frames read in pieces (a paced writer's): None with fewer than 5 of them."""
        if len(self.spans) < 5:
            return None
        per_byte = sorted(span / n for n, span in self.spans)
        return 10.0 / per_byte[len(per_byte) // 2]

    def close(self) -> None:
        self.port.close()
