"""A pseudo-terminal this process creates, whose slave end the peer opens like a device."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import socket
import termios
import tty
from pathlib import Path

from valter.line.base import READ_SIZE, Line, LineError, write_descriptor

#: Where the kernel puts pty slaves; a symlink into it is a stale link of a previous run.
PTS_DIR = "/dev/pts/"


class PtyLine(Line):
    """A pty read and written on its master; the slave is raw, without echo.

    One slave descriptor stays open here, so the master never sees EIO when the peer
    closes its side and reopens it. ``link`` (a path) is kept as a symlink to the current
    slave, moved atomically by :meth:`reopen`, like a udev by-id link. The link never
    replaces a file this process did not create: an existing ``link`` must be a symlink
    into /dev/pts (a stale link of an earlier run), else ValueError; :meth:`close`
    removes the link only while it still points at this pty. Nor does it take a link
    another live process serves (two emulators, or two gateways with ``--port pty://LINK``,
    on one path): each claims its link for its lifetime (:func:`claim_link`), and a
    second claim is refused with ValueError.
    """

    def __init__(self, link: str | Path | None = None) -> None:
        self.link = Path(link) if link is not None else None
        self._claim: socket.socket | None = None
        if self.link is not None:
            _check_replaceable(self.link)
            self._claim = claim_link(self.link)
        self.generation = 0
        try:
            self._open()
        except BaseException:
            self._release()
            raise
        self.url = f"pty://{self.link or ''}"

    def _open(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave, termios.TCSANOW)
        attrs = termios.tcgetattr(slave)
        attrs[3] &= ~(termios.ECHO | termios.ECHONL | termios.ICANON)
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + f".{os.getpid()}.tmp")
            with contextlib.suppress(FileNotFoundError):
                if tmp.is_symlink():
                    tmp.unlink()
            made = False
            try:
                tmp.symlink_to(self.path)
                made = True
                tmp.replace(self.link)
            except OSError as exc:  # a read-only or foreign folder
                if made:
                    tmp.unlink()
                self._close_fds()
                raise LineError(f"pty link {self.link}: cannot create ({exc.strerror})") from None

    def fileno(self) -> int:
        return self._master

    def read(self, size: int = READ_SIZE) -> bytes:
        try:
            return os.read(self._master, size)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:  # no slave open: cannot happen while we hold one
                return b""
            raise LineError(f"read from {self.path}: {exc.strerror}") from None

    def write(self, data: bytes) -> int:
        return write_descriptor(self._master, data, self.path)

    def reopen(self) -> str:
        """Close the pty and create a new one (the link moves to it); returns its path."""
        self._close_fds()
        self._open()
        self.generation += 1
        return self.path

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def close(self) -> None:
        self._close_fds()
        if self.link is not None:
            with contextlib.suppress(OSError):
                if self.link.is_symlink() and os.readlink(self.link) == self.path:
                    self.link.unlink()
        self._release()

    def _release(self) -> None:
        if self._claim is not None:
            self._claim.close()
            self._claim = None


def claim_link(link: Path) -> socket.socket:
    """Claim the pty link ``link`` for this process: a Unix socket bound to a name in
    Linux's abstract namespace (a hash of the link's path, its folder resolved), which the
    kernel releases when the socket closes or the process dies, so no lock file is left
    behind, even after SIGKILL. ValueError if a live process holds the claim."""
    claim = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        where = os.path.join(os.path.realpath(link.parent), link.name)
        claim.bind(b"\0valter-pty-link:" + hashlib.sha256(os.fsencode(where)).hexdigest().encode())
    except OSError as exc:
        claim.close()
        if exc.errno != errno.EADDRINUSE:
            raise
        raise ValueError(
            f"pty link {link} is served by another live process (a second emulator or "
            "gateway on the same path would take the line from the first); stop that one "
            "or choose another path"
        ) from None
    return claim


def _check_replaceable(link: Path) -> None:
    """ValueError unless ``link`` is absent or a symlink into /dev/pts, in an existing
    folder."""
    if not link.parent.is_dir():
        raise ValueError(f"pty link {link}: {link.parent} is not an existing folder")
    if not link.is_symlink():
        if link.exists():
            raise ValueError(
                f"pty link {link} exists and is not a symlink; refusing to replace a file "
                "this process did not create (remove it or choose another path)"
            )
        return
    target = os.readlink(link)
    if not target.startswith(PTS_DIR):
        raise ValueError(
            f"pty link {link} is a symlink to {target}, not to a pty in {PTS_DIR}; refusing "
            "to replace it (remove it or choose another path)"
        )
