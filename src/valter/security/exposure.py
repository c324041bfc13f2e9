"""Is a process about to listen where others can reach it, without authentication?

A Zenoh listener on anything but loopback (a LAN address, ``0.0.0.0``, ``[::]``, a host
name, an interface) accepts sessions from the network; without authentication any of them
may publish samples that steer the arm (issue 11, defect 1). :func:`exposure_problem`
says so, and the gateway refuses to start on it unless the operator gives ``--insecure``.

A listener counts as authenticated when every session it accepts must prove an identity:
Zenoh user/password (``transport/auth/usrpwd`` with a ``dictionary_file``) on any link,
or, on a ``tls``/``quic`` link, mutual certificates (``transport/link/tls`` with
``enable_mtls`` and a ``root_ca_certificate``).

A listener is not the only way in. With **multicast scouting** (``scouting/multicast/
enabled``, on in Zenoh's defaults) a peer answers and autoconnects to any peer on the
network that scouts, on whatever locators that peer announces: only user/password
guards those sessions (a session of a user/password config neither accepts nor opens a
session without credentials; mutual TLS guards ``tls`` links only, and an intruder
announces ``tcp``). With **gossip scouting** (``scouting/gossip/enabled``, also on by
default) a peer connects to every peer its links tell it about: harmless while each link
stays on this host (each valter process checks its own), an opening once a link to
another host (a ``connect`` endpoint) is not authenticated.
"""

from __future__ import annotations

import ipaddress
import json
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import zenoh

#: what a Zenoh peer listens on when its config has no ``listen`` endpoints at all
ZENOH_PEER_DEFAULT_LISTEN = ("tcp/[::]:0",)
_LOCAL_ONLY = ("unixsock-stream", "unixpipe", "vsock")


def _host(endpoint: str) -> tuple[str, str]:
    """(protocol, host) of a Zenoh endpoint ``proto/host:port?config#metadata``."""
    proto, _, address = endpoint.partition("/")
    address = address.split("#", 1)[0].split("?", 1)[0]
    if address.startswith("["):
        return proto, address[1:].partition("]")[0]
    host, _, _ = address.rpartition(":")
    return proto, host or address


def is_loopback(endpoint: str) -> bool:
    """True when ``endpoint`` can only be reached from this host."""
    proto, host = _host(endpoint)
    if proto in _LOCAL_ONLY:
        return True
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name or an interface: it may resolve anywhere


def _get(config: Mapping[str, Any], path: str) -> Any:
    node: Any = config
    for part in path.split("/"):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def listen_endpoints(flags: Sequence[str], config: Mapping[str, Any] | None) -> list[str]:
    """The endpoints a process will listen on: ``flags`` (``--listen``) override the
    config file's; a file without any gives Zenoh's peer default (every interface)."""
    if flags:
        return list(flags)
    if config is None:
        return []
    endpoints = _endpoints(config, "listen")
    return list(ZENOH_PEER_DEFAULT_LISTEN) if endpoints is None else endpoints


def _authenticated(endpoint: str, config: Mapping[str, Any] | None) -> bool:
    if config is None:
        return False
    if _get(config, "transport/auth/usrpwd/dictionary_file"):
        return True
    proto, _ = _host(endpoint)
    tls = _get(config, "transport/link/tls") or {}
    return (
        proto in ("tls", "quic")
        and tls.get("enable_mtls") is True
        and bool(tls.get("root_ca_certificate") or tls.get("root_ca_certificate_base64"))
    )


def _endpoints(config: Mapping[str, Any], side: str) -> list[str] | None:
    """The config's ``listen`` or ``connect`` endpoints (a list, or one per mode); None
    when it gives none for the mode (Zenoh's default then applies)."""
    endpoints = _get(config, f"{side}/endpoints")
    if isinstance(endpoints, Mapping):  # per mode: {router: [...], peer: [...]}
        endpoints = endpoints.get(config.get("mode", "peer"))
    return [str(e) for e in endpoints] if isinstance(endpoints, list | tuple) else None


def _scouting(config: Mapping[str, Any], kind: str) -> bool:
    """Whether ``multicast`` or ``gossip`` scouting is on (both are in Zenoh's defaults)."""
    return _get(config, f"scouting/{kind}/enabled") is not False


def _authenticated_link(endpoint: str, config: Mapping[str, Any]) -> bool:
    """Whether a session this process opens to ``endpoint`` proves who is at the other
    end: it logs in with user/password (a Zenoh acceptor without user/password does not
    take such a session), or it is ``tls``/``quic`` with the deployment's root CA."""
    if _get(config, "transport/auth/usrpwd/user"):
        return True
    proto, _ = _host(endpoint)
    tls = _get(config, "transport/link/tls") or {}
    root = tls.get("root_ca_certificate") or tls.get("root_ca_certificate_base64")
    return proto in ("tls", "quic") and bool(root)


def exposure_problem(flags: Sequence[str], config: Mapping[str, Any] | None) -> str | None:
    """A one-line problem when a listener would accept unauthenticated sessions from
    beyond this host, or scouting would open them (see the module docstring), else None.
    ``flags``: the ``--listen`` endpoints; ``config``: the parsed Zenoh config file (None
    without one: valter's own peer config, multicast off)."""
    for endpoint in listen_endpoints(flags, config):
        if not is_loopback(endpoint) and not _authenticated(endpoint, config):
            return (
                f"zenoh listener {endpoint} is reachable from the network without "
                "authentication; give a --zenoh-config from `valter keys init` (user/password "
                "or TLS with mutual certificates), listen on 127.0.0.1, or say --insecure"
            )
    if config is None:
        return None
    usrpwd = _get(config, "transport/auth/usrpwd") or {}
    if _scouting(config, "multicast") and not (usrpwd.get("dictionary_file") or usrpwd.get("user")):
        return (
            "zenoh multicast scouting is on (scouting/multicast/enabled, on unless the config "
            "says false) without user/password: any peer on the network that scouts gets a "
            "session; set scouting: {multicast: {enabled: false}}, give a --zenoh-config from "
            "`valter keys init`, or say --insecure"
        )
    if _scouting(config, "gossip"):
        for endpoint in _endpoints(config, "connect") or ():
            if not is_loopback(endpoint) and not _authenticated_link(endpoint, config):
                return (
                    f"zenoh gossip scouting is on (scouting/gossip/enabled, on unless the "
                    f"config says false) and connect endpoint {endpoint} leaves this host "
                    "without authentication: every peer gossiped over it gets a session; set "
                    "scouting: {gossip: {enabled: false}}, give a --zenoh-config from "
                    "`valter keys init`, or say --insecure"
                )
    return None


def exposure_problem_of_config(config: zenoh.Config) -> str | None:
    """:func:`exposure_problem` of the session config a process will open (``--listen``
    and file merged, Zenoh's defaults filled in), read back from Zenoh itself."""

    def get(key: str) -> Any:
        try:
            return json.loads(config.get_json(key))
        except Exception:  # a key this Zenoh version does not know: not set
            return None

    tls = {
        name: get(f"transport/link/tls/{name}")
        for name in ("enable_mtls", "root_ca_certificate", "root_ca_certificate_base64")
    }
    effective = {
        "mode": get("mode") or "peer",
        "listen": {"endpoints": get("listen/endpoints") or []},
        "connect": {"endpoints": get("connect/endpoints") or []},
        "scouting": {
            kind: {"enabled": get(f"scouting/{kind}/enabled")} for kind in ("multicast", "gossip")
        },
        "transport": {
            "auth": {
                "usrpwd": {
                    name: get(f"transport/auth/usrpwd/{name}")
                    for name in ("dictionary_file", "user")
                }
            },
            "link": {"tls": tls},
        },
    }
    return exposure_problem([], effective)
