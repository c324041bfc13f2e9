"""A deployment's key store, as ``valter keys init DIR`` writes it (docs/security.md).

Layout (every file mode 0600, every folder 0700)::

    DIR/deployment.json          what was generated: robot, roles, sensors (no secrets)
    DIR/ca/ca.pem, ca-key.pem    the deployment's CA (keep ca-key.pem offline)
    DIR/<user>/                  one folder per role, to copy to the host that runs it:
        zenoh.json5              TLS with mutual certificates + access control (the default)
        zenoh-usrpwd.json5       TCP + user/password + access control (labs; see acl.py)
        passwords.txt            Zenoh's user:password dictionary (checks connecting peers)
        ca.pem, cert.pem, key.pem
        sample-keys.json         HMAC keys: the gateway's holds every sensor's, a sensor's
                                 only its own; other roles have none

Users: ``gateway``, ``emulator``, ``operator`` and ``sensor.<kind>.<id>`` per sensor.
The configs name their files by absolute path: after moving DIR, run init again.
"""

from __future__ import annotations

import datetime
import json
import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from valter.argv import parse_text, read_text_file
from valter.bus.keys import check_chunk, sensor_key
from valter.security.acl import (
    FLAVOURS,
    RoleFiles,
    SensorIdentity,
    access_control,
    render,
    role_config,
)
from valter.security.files import make_private_dir, write_private

MANIFEST = "deployment.json"
MANIFEST_SCHEMA = "valter.keys/1"
SAMPLE_KEYS = "sample-keys.json"
SAMPLE_KEYS_SCHEMA = "valter.sample-keys/1"
CONFIGS = {"tls": "zenoh.json5", "usrpwd": "zenoh-usrpwd.json5"}
BASE_ROLES = ("gateway", "emulator", "operator")
#: default validity of the CA and the role certificates (days)
DEFAULT_DAYS = 365
#: bytes of each per-sensor HMAC-SHA256 key
KEY_BYTES = 32
#: largest sample-keys.json or deployment.json read (one sensor's entry is ~130 bytes)
MAX_SAMPLE_KEYS_BYTES = 1_048_576


class KeystoreError(ValueError):
    """The key store cannot be written or read; the message says why. ``usage`` is False
    when the cause is the file system (cannot write), True when it is what was asked."""

    def __init__(self, message: str, *, usage: bool = True) -> None:
        super().__init__(message)
        self.usage = usage


def parse_sensor(text: str) -> tuple[str, str]:
    """``KIND/ID`` -> (kind, id), each a valid key chunk."""
    kind, sep, sensor_id = text.partition("/")
    if not sep:
        raise KeystoreError(f"sensor {text!r}; allowed: KIND/ID, e.g. ultrasound/ultrasound0")
    try:
        return check_chunk("sensor kind", kind), check_chunk("sensor id", sensor_id)
    except ValueError as exc:
        raise KeystoreError(f"sensor {text!r}: {exc}") from None


def check_hosts(hosts: Sequence[str]) -> list[str]:
    """``hosts`` (the certificates' extra names), each checked by
    :func:`valter.security.pki.check_host`; :class:`KeystoreError` for the first bad one."""
    from valter.security.pki import check_host

    try:
        return [check_host(h) for h in hosts]
    except ValueError as exc:
        raise KeystoreError(str(exc)) from None


def sensor_user(kind: str, sensor_id: str) -> str:
    """The Zenoh user (and certificate CN) of a sensor."""
    return f"sensor.{kind}.{sensor_id}"


@dataclass(frozen=True)
class Deployment:
    """What ``valter keys init`` generated in ``root``."""

    root: Path
    robot: str
    users: tuple[str, ...]
    sensors: tuple[str, ...]  # KIND/ID
    expires: datetime.datetime  # UTC, when the CA and the certificates stop being valid

    def expired(self, now: datetime.datetime | None = None) -> bool:
        return (now or datetime.datetime.now(datetime.UTC)) >= self.expires

    def role_dir(self, user: str) -> Path:
        if user not in self.users:
            raise KeystoreError(f"role {user!r} is not in {self.root}; allowed: {self.users}")
        return self.root / user

    def zenoh_config(self, user: str, flavour: str = "tls") -> Path:
        """The Zenoh config file of role ``user`` (``tls`` or ``usrpwd``)."""
        return self.role_dir(user) / CONFIGS[flavour]

    def sample_keys(self, user: str) -> Path:
        """The HMAC key file of role ``user`` (the gateway or a sensor)."""
        return self.role_dir(user) / SAMPLE_KEYS

    @classmethod
    def load(cls, root: str | Path) -> Deployment:
        root = Path(root)
        manifest = root / MANIFEST
        if not manifest.is_file():  # absent, or a folder, a device, a FIFO
            why = "not a file" if manifest.exists() else "No such file or directory"
            raise KeystoreError(f"{root}: no key store ({why}); run `valter keys init`")
        try:
            text = read_text_file(manifest, MAX_SAMPLE_KEYS_BYTES)
        except ValueError as exc:
            raise KeystoreError(str(exc)) from None
        try:
            data = json.loads(text)
        except (ValueError, RecursionError) as exc:  # json nests by recursion
            raise KeystoreError(f"{manifest}: not JSON ({exc})") from None
        if not isinstance(data, dict) or data.get("schema") != MANIFEST_SCHEMA:
            raise KeystoreError(f"{root / MANIFEST}: not a {MANIFEST_SCHEMA} manifest")
        try:
            expires = datetime.datetime.fromisoformat(data["expires_utc"])
            return cls(
                root, str(data["robot"]), tuple(data["users"]), tuple(data["sensors"]), expires
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise KeystoreError(f"{root / MANIFEST}: damaged ({exc!r})") from None


def init_keystore(
    root: str | Path,
    robot: str = "puma",
    sensors: Sequence[str] = ("ultrasound/ultrasound0",),
    *,
    hosts: Sequence[str] = (),
    days: int = DEFAULT_DAYS,
    force: bool = False,
) -> Deployment:
    """Generate every credential of one deployment into ``root`` (see the module doc).

    Refuses (:class:`KeystoreError`) when ``root`` already holds a key store, unless
    ``force``; files that are not the key store's are never touched.
    """
    root = Path(root).absolute()
    if not (isinstance(days, int) and 1 <= days <= 3650):
        raise KeystoreError(f"certificate validity {days!r} days; allowed: 1..3650")
    try:
        check_chunk("robot", robot)
    except ValueError as exc:
        raise KeystoreError(str(exc)) from None
    hosts = check_hosts(hosts)
    parsed = [parse_sensor(s) for s in sensors]
    if not parsed:
        raise KeystoreError("no sensor; allowed: at least one KIND/ID")
    identities = [SensorIdentity(sensor_user(k, i), sensor_key(robot, k, i)) for k, i in parsed]
    users = [*BASE_ROLES, *(s.user for s in identities)]
    if len(set(users)) != len(users):
        raise KeystoreError(f"sensors {list(sensors)} repeat a user name: {users}")
    if (root / MANIFEST).exists() and not force:
        raise KeystoreError(f"{root} already holds a key store; give --force to replace it")
    expires = datetime.datetime.now(datetime.UTC) + datetime.timedelta(days=days)
    try:
        make_private_dir(root)
        _write_all(root, robot, identities, users, hosts, days, expires)
    except OSError as exc:
        raise KeystoreError(f"{exc.filename or root}: {exc.strerror}", usage=False) from None
    except ValueError as exc:
        raise KeystoreError(str(exc)) from None
    sensor_names = tuple(f"{k}/{i}" for k, i in parsed)
    return Deployment(root, robot, tuple(users), sensor_names, expires)


def _write_all(
    root: Path,
    robot: str,
    identities: list[SensorIdentity],
    users: list[str],
    hosts: list[str],
    days: int,
    expires: datetime.datetime,
) -> None:
    from valter.security.pki import issue, make_ca  # cryptography: only when generating

    ca = make_ca(f"{robot} {root.name}", days)
    make_private_dir(root / "ca")
    write_private(root / "ca" / "ca.pem", ca.cert_pem)
    write_private(root / "ca" / "ca-key.pem", ca.key_pem)
    passwords = {user: secrets.token_urlsafe(24) for user in users}
    dictionary = "".join(f"{u}:{p}\n" for u, p in passwords.items())
    hmac_keys = {s.key: secrets.token_hex(KEY_BYTES) for s in identities}
    acls = {f: access_control(robot, identities, users, f) for f in FLAVOURS}
    for user in users:
        folder = root / user
        make_private_dir(folder)
        files = RoleFiles(
            str(folder / "passwords.txt"),
            str(folder / "ca.pem"),
            str(folder / "cert.pem"),
            str(folder / "key.pem"),
        )
        issued = issue(ca, user, hosts, days)
        write_private(Path(files.ca), ca.cert_pem)
        write_private(Path(files.cert), issued.cert_pem)
        write_private(Path(files.key), issued.key_pem)
        write_private(Path(files.passwords), dictionary)
        for flavour, name in CONFIGS.items():
            config = role_config(user, passwords[user], files, acls[flavour], flavour)
            note = (
                f"valter Zenoh config of role {user!r}, robot {robot!r} ({flavour}),\n"
                f"written by `valter keys init`; see docs/security.md. Secret: mode 0600."
            )
            write_private(folder / name, render(config, note))
        own = {
            k: v for k, v in hmac_keys.items() if user == "gateway" or _owner(k, identities) == user
        }
        if own:
            write_private(folder / SAMPLE_KEYS, _sample_keys_json(robot, own))
    manifest: dict[str, Any] = {
        "schema": MANIFEST_SCHEMA,
        "robot": robot,
        "users": users,
        "sensors": [s.key.split("/", 3)[3] for s in identities],
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "days": days,
        "expires_utc": expires.isoformat(timespec="seconds"),
        "hosts": hosts,
    }
    write_private(root / MANIFEST, json.dumps(manifest, indent=2) + "\n")


def _owner(key: str, identities: list[SensorIdentity]) -> str:
    return next(s.user for s in identities if s.key == key)


def _sample_keys_json(robot: str, keys: dict[str, str]) -> str:
    return json.dumps({"schema": SAMPLE_KEYS_SCHEMA, "robot": robot, "keys": keys}, indent=2) + "\n"


def load_sample_keys(path: str | Path) -> dict[str, bytes]:
    """The HMAC keys of a ``sample-keys.json`` (or of a key store folder: its gateway's
    keys; or of a role folder), by sensor sample key. :class:`KeystoreError` if ``path``
    is neither a folder nor a regular file (a device, a FIFO), or the file is larger than
    :data:`MAX_SAMPLE_KEYS_BYTES`, not JSON or not a sample-keys file."""
    path = Path(path)
    if path.is_dir():
        path = path / "gateway" / SAMPLE_KEYS if (path / MANIFEST).exists() else path / SAMPLE_KEYS
    elif path.exists() and not path.is_file():
        raise KeystoreError(
            f"sample keys {path}: not a file; allowed: a key store folder, a role folder or "
            f"its {SAMPLE_KEYS}"
        )
    try:
        text = read_text_file(path, MAX_SAMPLE_KEYS_BYTES)
        data = parse_text(text, path, json.loads, "JSON")
    except ValueError as exc:  # unreadable, too large, not UTF-8, not JSON, too deep
        raise KeystoreError(f"sample keys {exc}") from None
    if not isinstance(data, dict) or data.get("schema") != SAMPLE_KEYS_SCHEMA:
        raise KeystoreError(f"sample keys {path}: not a {SAMPLE_KEYS_SCHEMA} file")
    keys = data.get("keys")
    if not isinstance(keys, dict) or not keys:
        raise KeystoreError(f"sample keys {path}: no keys")
    out: dict[str, bytes] = {}
    for key, text in keys.items():
        try:
            raw = bytes.fromhex(text)
        except (TypeError, ValueError):
            raw = b""
        if len(raw) < 16:
            raise KeystoreError(f"sample keys {path}: key of {key!r} is not 16+ bytes of hex")
        out[str(key)] = raw
    return out
