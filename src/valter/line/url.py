"""Line URLs: which kind of line a string names, checked before anything is opened.

A malformed URL is a usage error (:class:`ValueError` naming the URL and the allowed
forms) and never retried; a well-formed one whose device is absent is a
:class:`~valter.line.base.LineError` when opened, and may be retried.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

ALLOWED = (
    "a device path (/dev/ttyUSB0, a pty such as /dev/pts/3), socket://HOST:PORT, "
    "rfc2217://HOST:PORT, loop:// or pty://[LINK]"
)


@dataclass(frozen=True)
class LineUrl:
    """A parsed line URL: ``kind`` is ``device``, ``socket``, ``rfc2217``, ``loop`` or
    ``pty``; ``target`` the device path, ``HOST:PORT`` or pty link (may be empty)."""

    url: str
    kind: str
    target: str


def parse_url(url: str) -> LineUrl:
    """Check ``url`` and say what kind of line it names; ValueError if malformed."""
    if not isinstance(url, str) or not url.strip():
        raise ValueError(f"line {url!r} is empty; allowed: {ALLOWED}")
    if "\x00" in url:
        raise ValueError(f"line {url!r} contains a NUL byte; allowed: {ALLOWED}")
    if "://" not in url:
        return LineUrl(url, "device", url)
    scheme, rest = url.split("://", 1)
    scheme = scheme.lower()
    if scheme in ("socket", "rfc2217"):
        return LineUrl(url, scheme, _host_port(url))
    if scheme == "loop":
        if rest and not rest.startswith("?"):
            raise ValueError(f"line {url!r}: loop:// takes no address; allowed: {ALLOWED}")
        return LineUrl(url, "loop", "")
    if scheme == "pty":
        return LineUrl(url, "pty", rest)
    raise ValueError(f"line {url!r}: unknown scheme {scheme + '://'!r}; allowed: {ALLOWED}")


def _host_port(url: str) -> str:
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:  # "Port could not be cast to integer value" or out of range
        port = None
    if not parts.hostname or port is None or not 0 < port < 65536:
        raise ValueError(
            f"line {url!r}: needs HOST:PORT with a port number in 1..65535; allowed: {ALLOWED}"
        )
    if parts.path not in ("", "/"):
        raise ValueError(f"line {url!r}: unexpected path {parts.path!r}; allowed: {ALLOWED}")
    return f"{parts.hostname}:{port}"


@dataclass(frozen=True)
class LineUrlKind:
    """The :mod:`valter.schema` kind of a line URL (``empty_ok``: "" means not given yet,
    as a config file may leave it to a flag; a program that needs a line still refuses to
    run without one)."""

    empty_ok: bool = False

    def describe(self) -> str:
        return ALLOWED + (
            "; required (empty, not given, is refused at start)" if self.empty_ok else ""
        )

    def checker(self) -> Callable[[Any], str | None]:
        empty_ok = self.empty_ok

        def check_url(value: Any) -> str | None:
            if not isinstance(value, str):
                return None
            if value == "" and empty_ok:
                return value
            try:
                parse_url(value)
            except ValueError:
                return None
            return value

        return check_url

    def parse(self, text: str) -> str:
        if text == "" and self.empty_ok:
            return text
        parse_url(text)
        return text

    def json_schema(self) -> dict[str, Any]:
        return {"type": "string", "description": self.describe()}
