"""Serial lines: one :class:`Line` interface, one class per kind, chosen by URL.

:func:`open_line` parses the URL (:func:`parse_url`; a malformed one is a ValueError
naming it and the allowed forms, a usage error) and opens the class of its kind, like
python-can's ``interfaces/``:

==============================  ===================  ===========================
URL                             class                input
==============================  ===================  ===========================
``/dev/ttyUSB0``, ``/dev/pts/3`` :class:`DeviceLine`   raw descriptor
``socket://HOST:PORT``          :class:`SocketLine`  descriptor (pyserial reads)
``rfc2217://HOST:PORT``         :class:`Rfc2217Line` polled
``loop://``                     :class:`LoopLine`    polled
``pty://[LINK]``                :class:`PtyLine`     raw descriptor (the master)
==============================  ===================  ===========================

Opening a well-formed URL whose device is absent raises :class:`LineError` (an
OSError), which the owner may retry with backoff; :class:`LineRefused` (one of them) says
not to: a device another process holds locked, a raw pty path (/dev/pts/N) that is gone.
:class:`OutputLine` paces written bytes at the 8N1 byte time of a baud rate. The
gateway's asyncio transport (gateway/transport.py) and the emulator's ports
(emulator/ports.py) are adapters over this package.
"""

from __future__ import annotations

from valter.line.base import READ_SIZE, Line, LineError, LineRefused
from valter.line.pacing import OutputLine
from valter.line.pty import PtyLine
from valter.line.serial_lines import DeviceLine, LoopLine, Rfc2217Line, SocketLine
from valter.line.url import ALLOWED, LineUrl, LineUrlKind, parse_url

#: The class of each URL kind.
KINDS: dict[str, type[Line]] = {
    "device": DeviceLine,
    "socket": SocketLine,
    "rfc2217": Rfc2217Line,
    "loop": LoopLine,
}


def open_line(url: str, baud: int = 19200) -> Line:
    """Open the line ``url`` names at ``baud`` (8N1); ValueError if ``url`` is malformed
    (or names a pty link that may not be replaced), :class:`LineError` if it cannot be
    opened now."""
    parsed = parse_url(url)
    if parsed.kind == "pty":
        return PtyLine(parsed.target or None)
    return KINDS[parsed.kind](url, baud)


__all__ = [
    "ALLOWED",
    "KINDS",
    "READ_SIZE",
    "DeviceLine",
    "Line",
    "LineError",
    "LineRefused",
    "LineUrl",
    "LineUrlKind",
    "LoopLine",
    "OutputLine",
    "PtyLine",
    "Rfc2217Line",
    "SocketLine",
    "open_line",
    "parse_url",
]
