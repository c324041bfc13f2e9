"""Lines opened through pyserial: devices (and the slave end of a pty), ``socket://``,
``rfc2217://`` and ``loop://``; one class per kind.

All are 8N1 without flow control and ``timeout=0`` (reads never wait). Devices are read
and written on their raw descriptor with :func:`os.read` / :func:`os.write` (pyserial
opens them ``O_NONBLOCK``; its own ``read`` adds a ``select`` and about 20 us of Python
per call, which the gateway's reply path cannot spare, docs/gateway.md). ``socket://``
goes through pyserial (it sets its socket non-blocking and exposes ``fileno``);
``rfc2217://`` and ``loop://`` have no descriptor and are polled.
"""

from __future__ import annotations

import contextlib
import os
import select
from typing import Any, ClassVar

import serial

from valter.line.base import READ_SIZE, Line, LineError, write_descriptor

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
            raise LineError(f"cannot open {self.url}: {exc}") from None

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
    """A serial device or any tty path (the slave end of a pty), on its raw descriptor."""

    def fileno(self) -> int:
        return self._fd

    def _open(self) -> serial.SerialBase:
        ser = super()._open()
        fd = getattr(ser, "fd", None)
        if not isinstance(fd, int):
            ser.close()
            raise LineError(f"cannot open {self.url}: no file descriptor")
        self._fd = fd
        return ser

    def read(self, size: int = READ_SIZE) -> bytes:
        try:
            data = os.read(self._fd, size)
        except BlockingIOError:
            return b""
        except OSError as exc:  # EIO: a pty whose other end closed; a vanished USB device
            raise LineError(f"read from {self.url}: {exc.strerror}") from None
        if not data and _hung_up(self._fd):  # a tty with nothing waiting also reads b""
            raise LineError(f"{self.url} hung up")
        return data

    def write(self, data: bytes) -> int:
        return write_descriptor(self._fd, data, self.url)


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
