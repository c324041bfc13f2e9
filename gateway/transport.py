"""The serial line on the asyncio loop: non-blocking, no thread of ours touches the port.

:class:`SerialTransport` opens the port with ``serial.serial_for_url(port, baudrate,
timeout=0)`` (non-blocking reads) and, except for ``rfc2217://`` (whose client refuses
it), ``write_timeout=0`` (non-blocking writes), then:

- devices, ptys and ``socket://`` (pyserial's socket handler sets its socket
  non-blocking and exposes ``fileno()``): ``loop.add_reader(fd)``, so bytes are read the
  moment they arrive;
- ``rfc2217://`` and other handlers without a file descriptor: pyserial runs the telnet
  protocol on its own reader thread and buffers the data, so the loop polls
  ``in_waiting`` every ``poll_s`` (1 ms) and reads what is there, never blocking.

Writes go straight to the port; what the OS does not take at once (a full pty or socket
buffer) is kept and written when the fd is writable. A read error, an EOF or a hangup
(EIO from a pty whose other end closed, a vanished USB device) calls ``on_lost`` once;
the owner closes the transport and reopens the path with backoff.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import os
import time
from collections.abc import Callable

import serial


class SerialTransport:
    """One open port. ``on_data(data, read_ns)`` gets every chunk read with the
    monotonic time (ns) the read returned; ``on_lost(reason)`` is called once."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        port: str,
        baud: int,
        on_data: Callable[[bytes, int], None],
        on_lost: Callable[[str], None],
        *,
        poll_s: float = 0.001,
    ) -> None:
        self.loop, self.port = loop, port
        self._on_data, self._on_lost = on_data, on_lost
        self._pending = bytearray()
        self._closed = False
        self._poll: asyncio.TimerHandle | None = None
        self._poll_s = poll_s
        # pyserial's rfc2217 client refuses write_timeout; its writes go to a TCP socket
        # through pyserial's own lock and return at once for reply-sized data.
        options = {} if port.startswith("rfc2217://") else {"write_timeout": 0}
        self.serial = serial.serial_for_url(port, baudrate=baud, timeout=0, **options)
        self.fd: int | None = None
        if not port.startswith("rfc2217://"):
            try:
                self.fd = self.serial.fileno()
            except (AttributeError, NotImplementedError, OSError, ValueError):
                self.fd = None
        #: the fd read and written directly (devices and ptys; socket:// goes through pyserial)
        self._raw_fd = self.fd if not port.startswith("socket://") else None
        if self.fd is not None:
            loop.add_reader(self.fd, self._readable)
        else:
            self._poll = loop.call_later(self._poll_s, self._poll_tick)

    @property
    def fd_backed(self) -> bool:
        return self.fd is not None

    def _readable(self) -> None:
        now = time.monotonic_ns()
        try:
            if self._raw_fd is not None:
                # pyserial's read() adds a select() and Python overhead per call (~20 us);
                # the loop already knows the fd is readable, and it is non-blocking.
                data = os.read(self._raw_fd, 65536)
            else:
                data = self.serial.read(65536)
        except BlockingIOError:
            return
        except (serial.SerialException, OSError) as exc:
            self._lost(f"read failed: {exc}")
            return
        if data:
            self._on_data(data, now)
        elif self._raw_fd is not None:
            # readable with nothing to read: the other end hung up
            self._lost("hangup (readable with no data)")

    def _poll_tick(self) -> None:
        if self._closed:
            return
        try:
            waiting = self.serial.in_waiting
        except (serial.SerialException, OSError) as exc:
            self._lost(f"poll failed: {exc}")
            return
        if waiting:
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
            if self._raw_fd is not None:
                written = os.write(self._raw_fd, data)
            else:
                written = self.serial.write(data) or 0
        except (serial.SerialException, OSError) as exc:
            if isinstance(exc, OSError) and exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                written = 0
            else:
                self._lost(f"write failed: {exc}")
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

    def _lost(self, reason: str) -> None:
        if not self._closed:
            self.close()
            self._on_lost(reason)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.fd is not None:
            self.loop.remove_reader(self.fd)
            self.loop.remove_writer(self.fd)
        if self._poll is not None:
            self._poll.cancel()
        with contextlib.suppress(serial.SerialException, OSError):
            self.serial.close()
