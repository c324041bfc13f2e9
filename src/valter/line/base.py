"""The Line interface: one open serial line, read and written without blocking."""

from __future__ import annotations

import os
from abc import ABC, abstractmethod

#: Largest read in one call, in bytes.
READ_SIZE = 65536


class LineError(OSError):
    """A line could not be opened, or failed or hung up while open (like pyserial's
    SerialException, an OSError). The owner may retry: a device may come back."""


class LineRefused(LineError):
    """A :class:`LineError` that opening the line again would not mend, or could mend
    onto the wrong peer: the port is locked by another process (a second host on one
    line), or it is a raw pty path (/dev/pts/N) that is gone, whose number the kernel
    gives to the next pty opened. The owner stops instead of retrying; the message says
    why and what to do."""


class Line(ABC):
    """One open line (8N1, no flow control), read and written without blocking.

    ``url`` is what was opened; ``path`` is what a peer opens to reach the other end (a
    pty's slave path; the URL otherwise); ``generation`` counts :meth:`reopen` calls.
    :meth:`fileno` is the descriptor to wait on for input (``select``,
    ``loop.add_reader``), or None when the line must be polled (pyserial keeps the data
    of ``rfc2217://`` and ``loop://`` in its own buffers).
    """

    url: str
    path: str
    generation: int = 0

    @abstractmethod
    def fileno(self) -> int | None:
        """The descriptor to wait on for input and output, or None: poll instead."""

    @abstractmethod
    def read(self, size: int = READ_SIZE) -> bytes:
        """The bytes waiting, at most ``size`` (b"" when none); :class:`LineError` when
        the line failed or the other end hung up."""

    @abstractmethod
    def write(self, data: bytes) -> int:
        """Write what the line takes now; returns the count (the rest is the caller's).
        :class:`LineError` when the line failed."""

    @abstractmethod
    def reopen(self) -> str:
        """Close and open the line again; returns the new :attr:`path`."""

    @abstractmethod
    def close(self) -> None:
        """Release the line; safe to call twice."""


def write_descriptor(fd: int, data: bytes, where: str) -> int:
    """Write ``data`` to the non-blocking descriptor ``fd`` (a pty master, a device): the
    count it took, 0 when its buffer is full (EAGAIN and EWOULDBLOCK are a
    :class:`BlockingIOError`); :class:`LineError` ``write to WHERE: ...`` when it failed."""
    try:
        return os.write(fd, data)
    except BlockingIOError:
        return 0
    except OSError as exc:
        raise LineError(f"write to {where}: {exc.strerror}") from None
