"""Lines opened through pyserial: devices (and the slave end of a pty), ``socket://``,
``rfc2217://`` and ``loop://``; one class per kind.

All are 8N1 without flow control and ``timeout=0`` (reads never wait). Devices are opened
exclusively (pyserial's ``exclusive=True``: ``flock``, taken before the port is
configured): a second process that locks it likewise (another gateway) is refused with
:class:`~valter.line.base.LineRefused`. A raw pty slave path (/dev/pts/N, not a symlink
to one) that cannot be opened or hangs up is refused too: its number goes to the next pty
the kernel makes, so reopening it could reach another program. Devices are read
and written on their raw descriptor with :func:`os.read` / :func:`os.write` (pyserial
opens them ``O_NONBLOCK``; its own ``read`` adds a ``select`` and about 20 us of Python
per call, which the gateway's reply path cannot spare, docs/gateway.md). ``socket://``
goes through pyserial (it sets its socket non-blocking and exposes ``fileno``);
``rfc2217://`` and ``loop://`` have no descriptor and are polled.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
from typing import Any, ClassVar

import serial

from valter.line.base import READ_SIZE, Line, LineError, LineRefused, write_descriptor
from valter.line.pty import PTS_DIR

_SETTINGS: dict[str, Any] = {
    "bytesize": 8,
    "parity": "N",
    "stopbits": 1,
    "timeout": 0,
    "xonxoff": False,
    "rtscts": False,
}


class _PyserialLine(Line):
    """A line behind ``serial.serial_for_url``; ``options`` are the kind's own settings
    (writes never wait by default)."""

    options: ClassVar[dict[str, Any]] = {"write_timeout": 0}

    def __init__(self, url: str, baud: int) -> None:
        self.url = self.path = url
        self.baud = baud
        self.generation = 0
        self._serial = self._open()

    def _open(self) -> serial.SerialBase:
        try:
            return serial.serial_for_url(self.url, baudrate=self.baud, **_SETTINGS, **self.options)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise self._open_error(exc) from None

    def _open_error(self, exc: Exception) -> LineError:
        """The error to raise when opening failed with ``exc``."""
        return LineError(f"cannot open {self.url}: {exc}")

    def fileno(self) -> int | None:
        return None

    def read(self, size: int = READ_SIZE) -> bytes:
        try:
            waiting = self._serial.in_waiting
            return self._serial.read(min(waiting, size)) if waiting else b""
        except (serial.SerialException, OSError) as exc:
            raise LineError(f"read from {self.url}: {exc}") from None

    def write(self, data: bytes) -> int:
        try:
            return self._serial.write(data) or 0
        except (serial.SerialException, OSError) as exc:
            raise LineError(f"write to {self.url}: {exc}") from None

    def reopen(self) -> str:
        self.close()
        self._serial = self._open()
        self.generation += 1
        return self.path

    def close(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError):
            self._serial.close()


class DeviceLine(_PyserialLine):
    """A serial device or any tty path (the slave end of a pty), on its raw descriptor,
    locked against a second host."""

    options: ClassVar[dict[str, Any]] = {"write_timeout": 0, "exclusive": True}

    def fileno(self) -> int:
        return self._fd

    def _open(self) -> serial.SerialBase:
        self.raw_pty = is_raw_pty(self.url)
        ser = super()._open()
        fd = getattr(ser, "fd", None)
        if not isinstance(fd, int):
            ser.close()
            raise LineError(f"cannot open {self.url}: no file descriptor")
        self._fd = fd
        return ser

    def _open_error(self, exc: Exception) -> LineError:
        if getattr(exc, "errno", None) in _BUSY:
            return LineRefused(
                f"cannot open {self.url}: another process holds it (locked); a second host "
                "on one line would answer the same controller: stop that one first"
            )
        if self.raw_pty:
            return LineRefused(f"cannot open {self.url}: {exc}; not retried: {PTY_REUSED}")
        return super()._open_error(exc)

    def read(self, size: int = READ_SIZE) -> bytes:
        try:
            data = os.read(self._fd, size)
        except BlockingIOError:
            return b""
        except OSError as exc:  # EIO: a pty whose other end closed; a vanished USB device
            raise self._lost(f"read from {self.url}: {exc.strerror}") from None
        if not data and _hung_up(self._fd):  # a tty with nothing waiting also reads b""
            raise self._lost(f"{self.url} hung up")
        return data

    def write(self, data: bytes) -> int:
        try:
            return write_descriptor(self._fd, data, self.url)
        except LineError as exc:
            raise self._lost(str(exc)) from None

    def _lost(self, what: str) -> LineError:
        if self.raw_pty:
            return LineRefused(f"{what}; not reopened: {PTY_REUSED}")
        return LineError(what)


#: why a raw pty path is never reopened, and what to give instead
PTY_REUSED = (
    "a pty number is reused (the kernel gives it to the next pty opened, which may be "
    "another program's); give the emulator's --pty-link PATH, a link that moves to its "
    "new pty, to have the line reopened"
)
#: errno of a port another process holds: flock's EWOULDBLOCK (EAGAIN), TIOCEXCL's EBUSY
_BUSY = (errno.EAGAIN, errno.EWOULDBLOCK, errno.EBUSY)


def is_raw_pty(path: str) -> bool:
    """Whether ``path`` names a pty slave itself (/dev/pts/N), not a symlink to one."""
    return not os.path.islink(path) and os.path.realpath(path).startswith(PTS_DIR)


class SocketLine(_PyserialLine):
    """``socket://HOST:PORT``: a raw TCP connection (a terminal server's port)."""

    def fileno(self) -> int:
        return int(self._serial.fileno())

    def read(self, size: int = READ_SIZE) -> bytes:
        try:  # timeout=0: what the socket has now; b"" when nothing
            return self._serial.read(size)
        except (serial.SerialException, OSError) as exc:
            raise LineError(f"read from {self.url}: {exc}") from None


class Rfc2217Line(_PyserialLine):
    """``rfc2217://HOST:PORT``: a telnet-controlled serial port, polled. pyserial's
    client refuses ``write_timeout``; its writes go to a TCP socket through its own lock
    and return at once for reply-sized data."""

    options: ClassVar[dict[str, Any]] = {}


class LoopLine(_PyserialLine):
    """``loop://``: pyserial's loopback, what is written is read back (tests); polled.
    Its writes never block; with a zero write timeout it raises at once."""

    options: ClassVar[dict[str, Any]] = {"write_timeout": None}


def _hung_up(fd: int) -> bool:
    """Whether the other end of ``fd`` hung up (POLLHUP) or it failed."""
    poller = select.poll()
    poller.register(fd, select.POLLIN)
    return any(ev & (select.POLLHUP | select.POLLERR | select.POLLNVAL) for _, ev in poller.poll(0))
