"""``valter router``: the Zenoh router several arms share (eclipse-zenoh's router mode,
started from Python), with per-arm access control.

Each --arm ROBOT (repeatable) gets the users ROBOT.emulator, ROBOT.gateway, ROBOT.ros2 and
ROBOT.sensor.KIND.ID for each --sensor KIND/ID; the router lets each user publish only its
own keys (an arm's probe cannot feed another arm's gateway) and everyone read valter/**
(rules in valter.router, docs/deployment.md). Users and passwords come from --credentials
(lines USER:PASSWORD, mode 0600). --write-acl FILE writes the generated access control
(JSON) and the users, for review or for zenohd. --zenoh-config FILE starts from a config
of yours; its mode is set to router.

With --keystore DIR (from `valter keys init DIR --arm ROBOT ... --sensor KIND/ID`) the
router takes its arms and sensors from the key store, listens on tls/ endpoints (default:
the key store's router endpoint) with mutual TLS under the key store's CA, and its access
control matches each client by its certificate's common name, ROBOT.ROLE: a client
without a certificate of that CA cannot connect, and a certificate only publishes its own
keys.

Prints one JSON line when ready (zid, listen endpoints, users), runs until SIGINT or
SIGTERM, then prints one JSON line with what Zenoh refused (sessions without valid
credentials, messages the access control dropped: docs/security.md); while it runs, a
query on valter/_router/refusals (any user of the deployment) answers the same.
Exit codes: 0 stopped cleanly (or --write-acl written), 1 the router could not start or
--write-acl could not be written, 2 bad usage.
"""

from __future__ import annotations

import argparse
import json
import os
import stat
import sys
from pathlib import Path

from valter.argv import check_output_file, read_text_file
from valter.entry import stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "router",
        help="run the Zenoh router several arms share, with per-arm access control",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT",
        help="endpoint to listen on (repeatable; default tcp/127.0.0.1:7447)",
    )  # fmt: skip
    p.add_argument("--arm", action="append", default=[], metavar="ROBOT", help="an arm (repeat)")
    p.add_argument(
        "--sensor", action="append", default=[], metavar="KIND/ID",
        help="a sensor of every arm, e.g. ultrasound/probe (repeatable)",
    )  # fmt: skip
    p.add_argument("--credentials", type=Path, metavar="FILE", help="USER:PASSWORD lines")
    p.add_argument(
        "--keystore", type=Path, metavar="DIR",
        help="mutual TLS instead of passwords: the key store of `valter keys init DIR --arm "
        "ROBOT ...` (its arms and sensors; users matched by certificate common name)",
    )  # fmt: skip
    p.add_argument(
        "--ros-domain", action="append", type=int, default=[], metavar="ID",
        help="ROS domain id the arms' ROS 2 identities may publish topics in (repeatable; "
        "default 0)",
    )  # fmt: skip
    p.add_argument("--zenoh-config", type=Path, metavar="FILE", help="config to start from")
    p.add_argument(
        "--write-acl", type=Path, metavar="FILE", help="write the access control and exit"
    )
    p.add_argument(
        "--insecure", action="store_true",
        help="run without --credentials (no authentication, no access control)",
    )  # fmt: skip
    p.set_defaults(func=run)


def _plan(args: argparse.Namespace) -> tuple[dict[str, list[tuple[str, str]]], list[str]]:
    from valter.bus.config import ENDPOINT
    from valter.bus.keys import check_chunk

    if args.keystore is not None:
        return _plan_keystore(args)
    sensors = []
    for s in args.sensor:
        kind, _, sensor_id = s.partition("/")
        sensors.append((check_chunk("sensor kind", kind), check_chunk("sensor id", sensor_id)))
    arms = {check_chunk("robot", a): sensors for a in args.arm}
    if len(arms) != len(args.arm):
        raise ValueError(f"--arm given twice: {args.arm}")
    check = ENDPOINT.checker()
    for ep in args.listen:
        if check(ep) is None:
            raise ValueError(f"--listen {ep!r}; allowed: {ENDPOINT.describe()}")
    if not args.write_acl:
        if not arms and not args.insecure:
            raise ValueError("no --arm; allowed: one or more --arm ROBOT, or --insecure")
        if args.credentials is None and not args.insecure:
            raise ValueError("no --credentials FILE; allowed: a USER:PASSWORD file, or --insecure")
    return arms, args.listen


def _plan_keystore(args: argparse.Namespace) -> tuple[dict[str, list[tuple[str, str]]], list[str]]:
    """Arms, sensors and (by default) the listener from the key store's manifest."""
    from valter.security.router_keys import RouterDeployment

    exclusive = {
        "--arm": args.arm, "--sensor": args.sensor,
        "--credentials": args.credentials, "--insecure": args.insecure,
    }  # fmt: skip
    for flag, given in exclusive.items():
        if given:
            raise ValueError(
                f"{flag} with --keystore; allowed: one of them (the key store names the arms)"
            )
    deployment = RouterDeployment.load(args.keystore)  # KeystoreError is a ValueError
    listen = args.listen or [deployment.router]
    bad = [ep for ep in listen if not ep.startswith("tls/")]
    if bad:
        raise ValueError(f"--listen {bad[0]!r} with --keystore; allowed: tls/HOST:PORT endpoints")
    return deployment.arms, listen


def _check_credentials(path: Path, users: list[str]) -> None:
    try:
        mode = path.stat().st_mode
    except OSError as exc:
        raise ValueError(f"--credentials {path}: cannot read ({exc.strerror})") from None
    if not stat.S_ISREG(mode):
        raise ValueError(f"--credentials {path}: not a file; allowed: a USER:PASSWORD file")
    try:
        text = read_text_file(path)  # bounded: /dev/zero is refused, not read forever
    except ValueError as exc:
        raise ValueError(f"--credentials {exc}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"--credentials {path}: readable by others; allowed: mode 0600")
    known = {line.split(":", 1)[0] for line in text.splitlines() if ":" in line}
    missing = [u for u in users if u not in known]
    if missing:
        raise ValueError(f"--credentials {path}: no password for {', '.join(missing)}")


def run(args: argparse.Namespace) -> int:
    from valter.router import ROUTER_DEFAULT_LISTEN, access_control, router_config, user_names

    try:
        arms, listen = _plan(args)
        users = [u for robot, s in arms.items() for u in user_names(robot, s)]
        by = "cert" if args.keystore is not None else "user"
        acl = access_control(arms, by, args.ros_domain or [0]) if arms else None
        if args.write_acl:
            check_output_file(args.write_acl, "--write-acl")
            text = json.dumps({"access_control": acl, "users": users}, indent=1) + "\n"
            try:
                args.write_acl.write_text(text)
            except OSError as exc:  # a full disk
                print(
                    f"valter router: --write-acl {args.write_acl}: {exc.strerror}", file=sys.stderr
                )
                return 1
            return 0
        if args.credentials is not None:
            _check_credentials(args.credentials, users)
        from valter.bus.config import config_from_file

        base = config_from_file(args.zenoh_config) if args.zenoh_config else None
        tls = None
        if args.keystore is not None:
            from valter.security.router_keys import ROUTER, tls_link

            folder = args.keystore.absolute() / ROUTER
            tls = tls_link(folder / "ca.pem", folder / "cert.pem", folder / "key.pem")
        config = router_config(
            listen or ([] if base is not None else [ROUTER_DEFAULT_LISTEN]),
            acl=acl if not args.insecure else None,
            credentials_file=os.fspath(args.credentials) if args.credentials else None,
            base=base,
            tls=tls,
        )
    except ValueError as exc:
        print(f"valter router: {exc}", file=sys.stderr)
        return 2
    import zenoh

    from valter.bus import refusal_tap

    stop = stop_on_signals()
    tap = None
    if refusal_tap.wanted(config):  # what its authentication and access control refuse
        tap = refusal_tap.RefusalTap.install("valter router: its listeners and its clients", config)
    try:
        session = zenoh.open(config)
    except Exception as exc:  # zenoh.ZError: a port in use, a bad certificate...
        print(f"valter router: cannot start: {exc}", file=sys.stderr)
        return 1
    zid, queryable = str(session.info.zid()), None
    if tap is not None:
        key = refusal_tap.ROUTER_KEY
        queryable = session.declare_queryable(
            key, lambda q: q.reply(key, json.dumps({"zid": zid, **tap.summary()}))
        )
    try:
        ready = {
            "event": "ready", "zid": zid,
            "listen": listen or [ROUTER_DEFAULT_LISTEN], "users": users,
            "access_control": acl is not None and not args.insecure,
            "authentication": "mtls" if tls is not None else "usrpwd" if args.credentials
            else "none",
        }  # fmt: skip
        print(json.dumps(ready), flush=True)
        # the tap's counts taken every second: its reader's end is noticed (Zenoh's log
        # then goes to /dev/null, valter.bus.refusal_tap) without waiting for a query
        while not stop.wait(1.0):
            if tap is not None:
                tap.poll()
    finally:
        if queryable is not None:
            queryable.undeclare()
        session.close()
    if tap is not None:
        tap.close()
        print(json.dumps({"event": "stopped", "zenoh_refused": tap.summary()}), flush=True)
    return 0
