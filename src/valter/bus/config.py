"""Zenoh session configuration: from a JSON5 file, from flags, or a loopback peer for tests.

Conventions (protocols/zenoh.md, "Sessions"): every valter process is a Zenoh *peer*.
Without a config file or endpoint flags a process connects to :data:`DEFAULT_ENDPOINT`,
where the gateway listens (``valter-gateway --listen tcp/127.0.0.1:7447``), with
multicast scouting off and gossip scouting on, so peers that connect to the same
listener discover and connect to one another.
"""

from __future__ import annotations

import argparse
import collections
import json
import socket
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import json5

from valter.argv import add_field, parse_text, read_text_file
from valter.schema import Text

if TYPE_CHECKING:
    import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: A Zenoh endpoint: a protocol, a slash and an address.
ENDPOINT = Text(r"[a-z0-9]+/\S+", "an endpoint PROTOCOL/ADDRESS like tcp/127.0.0.1:7447")
_ENDPOINT_CHECK = ENDPOINT.checker()


#: how long a port :func:`free_port` gave stays reserved: time enough for the process it
#: was meant for to start and bind it (a gateway's imports take 1-2 s on a loaded machine)
PORT_RESERVED_S = 60.0
#: at most this many held at once (each holds a descriptor); the oldest goes first
PORT_RESERVATIONS_MAX = 256
_reserved: collections.deque[tuple[float, socket.socket]] = collections.deque()


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that was free a moment ago, and that no ``free_port`` call of
    this or another process on this machine gives out again for :data:`PORT_RESERVED_S`.

    The kernel draws a port bound to 0 from one range for every process, and the port is
    free again once the probe closes, so two calls (two ports for one run, or two test
    runs side by side) could both be given it and the second listener fail with "Address
    already in use". Each answer is claimed by binding the abstract Unix socket name
    ``valter-port-<port>`` (Linux: no file, gone when the holder closes or exits), and a
    port another call holds is skipped."""
    now = time.monotonic()
    while _reserved and (
        now - _reserved[0][0] > PORT_RESERVED_S or len(_reserved) >= PORT_RESERVATIONS_MAX
    ):
        _reserved.popleft()[1].close()
    for _ in range(64):
        port = _probe(host)
        claim = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            claim.bind(f"\0valter-port-{port}")
        except OSError:  # another call holds it
            claim.close()
            continue
        _reserved.append((now, claim))
        return port
    raise OSError(f"no free TCP port on {host}: 64 probes were each held by another call")


def _probe(host: str) -> int:
    """A port the kernel gives to a bind to port 0 on ``host``, closed again."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def loopback_endpoint(port: int) -> str:
    """``tcp/127.0.0.1:<port>``."""
    if not 0 < port < 65536:
        raise ValueError(f"port {port} is out of range; allowed: 1..65535")
    return f"tcp/127.0.0.1:{port}"


def peer_config(
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    *,
    gossip: bool = False,
) -> zenoh.Config:
    """A peer config listening on ``listen`` and connecting to ``connect`` endpoints, with
    multicast scouting off (``gossip`` selects gossip scouting). An empty ``listen``
    is written as ``listen: {endpoints: []}`` so the session opens no listener at all."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "true" if gossip else "false")
    return config


def loopback_config(
    listen_port: int | None = None, connect_ports: Sequence[int] = ()
) -> zenoh.Config:
    """Loopback peer config for tests and demos: listen on ``tcp/127.0.0.1:<listen_port>``
    (none when None), connect to each of ``connect_ports``; multicast and gossip off.

    With gossip off, peers only talk over the links they were given: make the links a
    full mesh (each later process connects to every earlier listener) when more than
    two processes must exchange data.
    """
    listen = [] if listen_port is None else [loopback_endpoint(listen_port)]
    return peer_config(listen, [loopback_endpoint(p) for p in connect_ports])


#: characters that end a JSON5 line comment, or that JSON5 does not take for white space,
#: where Python's str methods would differ: a comment holding one goes to json5
_ODD_IN_COMMENT = frozenset("\r\x0b\x0c\x1c\x1d\x1e\x1f\x85\u2028\u2029")


def loads_json5(text: str):
    """``json5.loads(text)``, by the json module when the text is plain JSON after its
    leading ``//`` comment lines (JSON is a subset of JSON5: the same value), as every
    config ``valter keys init`` writes is. json5's pure-Python parser took 0.14 s for one
    of those 4 kB files, in every process that starts. Deep nesting still raises
    RecursionError (which :func:`parse_text` reports), but json's limit is about 990
    levels where json5's is about 60 (Zenoh parses 5000)."""
    body = text
    while (rest := body.lstrip(" \t\n")).startswith("//"):
        end = rest.find("\n")
        comment = rest if end < 0 else rest[:end]
        if _ODD_IN_COMMENT.intersection(comment):
            return json5.loads(text)
        body = "" if end < 0 else rest[end + 1 :]
    try:
        return json.loads(body)
    except ValueError:
        return json5.loads(text)


def config_from_file(path: str | Path) -> zenoh.Config:
    """Load a Zenoh JSON5 config file; errors name the file and the problem."""
    import zenoh

    path = Path(path)
    try:
        text = read_text_file(path)
        parsed = parse_text(text, path, loads_json5, "JSON5")
    except ValueError as exc:
        raise ValueError(f"zenoh config {exc}") from None
    if not isinstance(parsed, dict):
        raise ValueError(
            f"zenoh config {path}: top level is {type(parsed).__name__}; allowed: object"
        )
    try:
        return zenoh.Config.from_json5(text)
    except Exception as exc:  # zenoh raises its own ZError for unknown keys and bad values
        raise ValueError(f"zenoh config {path}: refused by zenoh ({exc})") from None


def session_config(
    file: str | Path | None = None, listen: Sequence[str] = (), connect: Sequence[str] = ()
) -> zenoh.Config:
    """The Zenoh session config of a valter process, from plain values.

    ``file`` is a JSON5 config file (None or ``""``: none); ``listen`` and ``connect``
    endpoints override the file's. Without a file or endpoints the process is a peer
    connecting to :data:`DEFAULT_ENDPOINT` with gossip scouting. ValueError names a bad
    endpoint or file and what is allowed.
    """
    for endpoint in (*listen, *connect):
        if _ENDPOINT_CHECK(endpoint) is None:
            raise ValueError(f"zenoh endpoint {endpoint!r}; allowed: {ENDPOINT.describe()}")
    listen, connect = list(listen), list(connect)
    if not file:
        if not listen and not connect:
            connect = [DEFAULT_ENDPOINT]
        return peer_config(listen, connect, gossip=True)
    config = config_from_file(file)
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    return config


def add_zenoh_arguments(
    parser: argparse.ArgumentParser, title: str = "zenoh"
) -> argparse._ArgumentGroup:
    """Add ``--zenoh-config FILE``, ``--connect ENDPOINT`` and ``--listen ENDPOINT`` (the
    one spelling of these flags in every valter process) in a group named ``title``; pass
    ``args.zenoh_config, args.listen, args.connect`` to :func:`session_config`."""
    group = parser.add_argument_group(title)
    group.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh JSON5 config file (endpoint flags override its endpoints)",
    )
    add_field(
        group, "--connect", ENDPOINT, "", default=[], repeat=True, metavar="ENDPOINT",
        help=f"endpoint to connect to, e.g. {DEFAULT_ENDPOINT} (repeatable; default "
        f"{DEFAULT_ENDPOINT} when neither a config file nor --listen is given)",
    )  # fmt: skip
    add_field(
        group, "--listen", ENDPOINT, "", default=[], repeat=True, metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )  # fmt: skip
    return group
