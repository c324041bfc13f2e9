"""The key store of several arms behind one router: ``valter keys init DIR --arm A --arm B``.

One CA signs every certificate, so a certificate's common name says who holds it across
all arms (several per-arm CAs could each sign any name). Each role is named as the router
knows it (:func:`valter.router.user_names`), ``<robot>.<role>``, and that name is the
subject CN of its certificate: the router's access control matches its subjects by
``cert_common_names`` (:func:`valter.router.access_control` with ``by="cert"``).

Layout (files 0600, folders 0700)::

    DIR/deployment.json        schema valter.router-keys/1: arms, sensors, router endpoint
    DIR/ca/ca.pem, ca-key.pem  the CA (keep ca-key.pem offline)
    DIR/router/                the router's ca.pem, cert.pem, key.pem (``valter router
                               --keystore DIR`` builds its config: router mode, TLS with
                               mutual certificates, the per-arm access control)
    DIR/<robot>.<role>/        each process's ca.pem, cert.pem, key.pem and zenoh.json5:
                               a Zenoh client of the router over TLS (no access control of
                               its own: its only peer is the router, which enforces it);
                               the gateway's, each sensor's and the ROS 2 bridge's
                               sample-keys.json (the gateway holds its own arm's sensors'
                               keys, a sensor its own, the bridge that of
                               ``ultrasound/ros2-range``, what it republishes a Range as)

The configs name their files by absolute path.
"""

from __future__ import annotations

import datetime
import json
import re
import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from valter.argv import read_text_file
from valter.bus.keys import check_chunk, sensor_key
from valter.router import ROS2_SENSOR, user_names
from valter.security.acl import render
from valter.security.files import make_private_dir, write_private
from valter.security.keystore import (
    KEY_BYTES,
    MANIFEST,
    MAX_SAMPLE_KEYS_BYTES,
    SAMPLE_KEYS,
    KeystoreError,
    _sample_keys_json,
    check_hosts,
    parse_sensor,
)

SCHEMA = "valter.router-keys/1"
_ROUTER_ENDPOINT = re.compile(r"tls/(?P<host>\[[0-9A-Fa-f:.]+\]|[^:/\[\]]+):(?P<port>[0-9]{1,5})")
LOOPBACK = ("localhost", "127.0.0.1")  # in every certificate already
ROUTER = "router"


def tls_link(ca: Path, cert: Path, key: Path) -> dict[str, Any]:
    """``transport/link/tls`` with mutual certificates (as the per-arm key store's)."""
    return {
        "root_ca_certificate": str(ca),
        "listen_certificate": str(cert),
        "listen_private_key": str(key),
        "connect_certificate": str(cert),
        "connect_private_key": str(key),
        "enable_mtls": True,
        "verify_name_on_connect": True,
        "close_link_on_expiration": True,
    }


def client_config(router: str, folder: Path) -> dict[str, Any]:
    """A process's Zenoh client config: TLS to ``router`` with the files of ``folder``."""
    return {
        "mode": "client",
        "connect": {"endpoints": [router]},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {"tls": tls_link(folder / "ca.pem", folder / "cert.pem", folder / "key.pem")}
        },
    }


@dataclass(frozen=True)
class RouterDeployment:
    """What ``valter keys init DIR --arm ...`` generated in ``root``."""

    root: Path
    arms: dict[str, list[tuple[str, str]]]  # robot -> sensors (kind, id)
    router: str  # the endpoint the clients connect to

    def users(self) -> list[str]:
        """Every process's identity (its certificate's common name), arm by arm."""
        return [u for robot, sensors in self.arms.items() for u in user_names(robot, sensors)]

    def role_dir(self, user: str) -> Path:
        if user != ROUTER and user not in self.users():
            raise KeystoreError(f"role {user!r} is not in {self.root}; allowed: {self.users()}")
        return self.root / user

    def zenoh_config(self, user: str) -> Path:
        return self.role_dir(user) / "zenoh.json5"

    def sample_keys(self, user: str) -> Path:
        return self.role_dir(user) / SAMPLE_KEYS

    @classmethod
    def load(cls, root: str | Path) -> RouterDeployment:
        root = Path(root)
        try:
            data = json.loads(read_text_file(root / MANIFEST, MAX_SAMPLE_KEYS_BYTES))
        except (ValueError, RecursionError) as exc:  # unreadable, too large; json recurses
            raise KeystoreError(f"{root / MANIFEST}: no router key store ({exc})") from None
        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise KeystoreError(
                f"{root / MANIFEST}: not a {SCHEMA} key store (made by `valter keys init "
                "DIR --arm ROBOT ...`)"
            )
        try:
            arms = {str(r): [tuple(s.split("/", 1)) for s in data["sensors"]] for r in data["arms"]}
            return cls(root, arms, str(data["router"]))  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError) as exc:
            raise KeystoreError(f"{root / MANIFEST}: damaged ({exc!r})") from None


def init_router_keystore(
    root: str | Path,
    arms: Sequence[str],
    sensors: Sequence[str],
    *,
    router: str = "tls/127.0.0.1:7447",
    hosts: Sequence[str] = (),
    days: int = 365,
    force: bool = False,
) -> RouterDeployment:
    """Generate the credentials of ``arms`` (each with every sensor ``KIND/ID`` of
    ``sensors``) and their router into ``root``; :class:`KeystoreError` says why not."""
    from valter.security.pki import check_host, issue, make_ca

    root = Path(root).absolute()
    if not (isinstance(days, int) and 1 <= days <= 3650):
        raise KeystoreError(f"certificate validity {days!r} days; allowed: 1..3650")
    endpoint = _ROUTER_ENDPOINT.fullmatch(router)
    if not endpoint or not 1 <= int(endpoint["port"]) <= 65535:
        raise KeystoreError(
            f"router endpoint {router!r}; allowed: tls/HOST:PORT, PORT 1..65535 "
            "(an IPv6 HOST in brackets)"
        )
    try:
        robots = [check_chunk("robot", a) for a in arms]
    except ValueError as exc:
        raise KeystoreError(str(exc)) from None
    if not robots or len(set(robots)) != len(robots):
        raise KeystoreError(f"arms {list(arms)}; allowed: one or more distinct robot names")
    # the clients check the router's certificate against the host they connect to
    router_host = endpoint["host"].strip("[]")
    hosts = check_hosts(hosts)
    try:
        check_host(router_host)
    except ValueError as exc:
        raise KeystoreError(f"router endpoint {router!r}: {exc}") from None
    hosts += [router_host] if router_host not in (*hosts, *LOOPBACK) else []
    parsed = [parse_sensor(s) for s in sensors]
    if not parsed:
        raise KeystoreError("no sensor; allowed: at least one KIND/ID")
    if (root / MANIFEST).exists() and not force:
        raise KeystoreError(f"{root} already holds a key store; give --force to replace it")
    deployment = RouterDeployment(root, {r: list(parsed) for r in robots}, router)
    try:
        make_private_dir(root)
        ca = make_ca(f"router {root.name}", days)
        make_private_dir(root / "ca")
        write_private(root / "ca" / "ca.pem", ca.cert_pem)
        write_private(root / "ca" / "ca-key.pem", ca.key_pem)
        # the ROS 2 bridge signs its republished Range samples as sensor ROS2_SENSOR
        signers = [*parsed, ROS2_SENSOR]
        hmac_keys = {
            r: {sensor_key(r, k, i): secrets.token_hex(KEY_BYTES) for k, i in signers}
            for r in robots
        }
        for user in [ROUTER, *deployment.users()]:
            folder = root / user
            make_private_dir(folder)
            issued = issue(ca, user, hosts, days)
            write_private(folder / "ca.pem", ca.cert_pem)
            write_private(folder / "cert.pem", issued.cert_pem)
            write_private(folder / "key.pem", issued.key_pem)
            if user == ROUTER:
                continue
            robot, role = user.split(".", 1)
            write_private(
                folder / "zenoh.json5",
                render(
                    client_config(router, folder),
                    f"valter Zenoh client config of {user!r}, a client of the router at\n"
                    f"{router}; written by `valter keys init --arm`. Secret: mode 0600.",
                ),
            )
            keys = hmac_keys[robot]
            own = None
            if role.startswith("sensor."):
                own = sensor_key(robot, *role.split(".", 2)[1:])
            elif role == "ros2":
                own = sensor_key(robot, *ROS2_SENSOR)
            if own is not None:
                keys = {own: keys[own]}
            if role == "gateway" or own is not None:
                write_private(folder / SAMPLE_KEYS, _sample_keys_json(robot, keys))
        manifest = {
            "schema": SCHEMA,
            "arms": robots,
            "sensors": [f"{k}/{i}" for k, i in parsed],
            "router": router,
            "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "days": days,
            "hosts": list(hosts),
        }
        write_private(root / MANIFEST, json.dumps(manifest, indent=2) + "\n")
    except OSError as exc:
        raise KeystoreError(f"{exc.filename or root}: {exc.strerror}", usage=False) from None
    except ValueError as exc:
        raise KeystoreError(str(exc)) from None
    return deployment
