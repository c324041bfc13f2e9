"""The serial line on the asyncio loop: non-blocking, no thread of ours touches the port.

:class:`SerialTransport` adapts a :mod:`valter.line` line (opened by URL with
:func:`valter.line.open_line`) to the loop: a line with a descriptor (devices, ptys,
``socket://``) is watched with ``loop.add_reader(fd)``, so bytes are read the moment
they arrive; one without (``rfc2217://``, ``loop://``: pyserial buffers their data) is
polled every ``poll_s`` (1 ms), never blocking.

Writes go straight to the line; what the OS does not take at once (a full pty or socket
buffer) is kept and written when the descriptor is writable. A read error, an EOF or a
hangup (EIO from a pty whose other end closed, a vanished USB device) calls ``on_lost``
once with the :class:`~valter.line.LineError`; the owner closes the transport and reopens
the line after :class:`Backoff`'s wait, unless it is a :class:`~valter.line.LineRefused`.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

from valter.line import Line, LineError, open_line


class SerialTransport:
    """One open line. ``on_data(data, read_ns)`` gets every chunk read with the
    monotonic time (ns) the read returned; ``on_lost(error)`` is called once.

    ValueError if ``port`` is not a line URL (:data:`valter.line.ALLOWED`);
    :class:`~valter.line.LineError` (an OSError) if it cannot be opened now."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        port: str,
        baud: int,
        on_data: Callable[[bytes, int], None],
        on_lost: Callable[[LineError], None],
        *,
        poll_s: float = 0.001,
    ) -> None:
        self.loop, self.port = loop, port
        self._on_data, self._on_lost = on_data, on_lost
        self._pending = bytearray()
        self._closed = False
        self._poll: asyncio.TimerHandle | None = None
        self._poll_s = poll_s
        self.line: Line = open_line(port, baud)
        self._read, self._write = self.line.read, self.line.write
        self.fd = self.line.fileno()
        if self.fd is not None:
            loop.add_reader(self.fd, self._readable)
        else:
            self._poll = loop.call_later(self._poll_s, self._poll_tick)

    def _readable(self) -> None:
        now = time.monotonic_ns()
        data = self.read_now()
        if data:
            self._on_data(data, now)

    def read_now(self) -> bytes:
        """What is waiting on the line now, without blocking (b"": nothing, or the line
        was lost: ``on_lost`` has been called)."""
        if self._closed:
            return b""
        try:
            return self._read()
        except LineError as exc:
            self._lost(exc)
            return b""

    def _poll_tick(self) -> None:
        if self._closed:
            return
        self._readable()
        if not self._closed:
            self._poll = self.loop.call_later(self._poll_s, self._poll_tick)

    def write(self, data: bytes) -> None:
        """Write ``data`` now; what the OS does not take is written when possible."""
        if self._closed or not data:
            return
        if self._pending:
            self._pending += data
            return
        self._write_now(bytes(data))

    def _write_now(self, data: bytes) -> None:
        try:
            written = self._write(data)
        except LineError as exc:
            self._lost(exc)
            return
        if written < len(data):
            self._pending += data[written:]
            if self.fd is not None:
                self.loop.add_writer(self.fd, self._writable)

    def _writable(self) -> None:
        data, self._pending = bytes(self._pending), bytearray()
        if self.fd is not None:
            self.loop.remove_writer(self.fd)
        self._write_now(data)

    def _lost(self, error: LineError) -> None:
        if not self._closed:
            self.close()
            self._on_lost(error)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.fd is not None:
            self.loop.remove_reader(self.fd)
            self.loop.remove_writer(self.fd)
        if self._poll is not None:
            self._poll.cancel()
        self.line.close()


class Backoff:
    """The wait before each attempt to (re)open a line, in seconds.

    After a failed open the wait starts at ``initial_s`` and doubles up to ``max_s``. A
    line lost less than ``max_s`` after it opened counts as a failure too, so a port
    that opens and fails at once (``loop://`` before it was fixed, a server that accepts
    and closes) is retried at the backoff's pace, not in a spin. A line that stayed up
    longer is reopened at once. ``step`` in the results is True when the wait changed:
    log then, not at every retry.
    """

    def __init__(
        self, initial_s: float, max_s: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.initial_s, self.max_s, self._clock = initial_s, max_s, clock
        self.wait_s = 0.0
        self._opened_at: float | None = None

    def failed(self) -> tuple[float, bool]:
        """An open failed: (the wait before the next attempt, whether it is a new step)."""
        wait = min(self.max_s, 2 * self.wait_s) if self.wait_s else self.initial_s
        step, self.wait_s = wait != self.wait_s, wait
        return wait, step

    def opened(self) -> None:
        self._opened_at = self._clock()

    def lost(self) -> tuple[float, bool]:
        """The open line was lost: (the wait before reopening, whether it is a new step)."""
        up_s = self._clock() - self._opened_at if self._opened_at is not None else 0.0
        self._opened_at = None
        if up_s >= self.max_s:
            self.wait_s = 0.0
            return 0.0, True
        return self.failed()
