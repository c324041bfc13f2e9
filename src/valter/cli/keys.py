"""``valter keys init DIR``: generate every credential of one deployment (docs/security.md).

Writes, mode 0600 in folders of mode 0700: a CA and a mutual-TLS certificate per role,
a Zenoh user and password per role, an HMAC key per sensor, and for each role (gateway,
emulator, operator, sensor.<kind>.<id>) a folder with its Zenoh configs: ``zenoh.json5``
(TLS with mutual certificates: the default, for loopback and real networks alike) and
``zenoh-usrpwd.json5`` (user/password over TCP, for labs without certificates; read
docs/security.md first), both with the access control of the shipped template. Copy each
role's folder to the host that runs it and pass ``--zenoh-config DIR/<role>/zenoh.json5``;
the gateway gets ``--keystore DIR/gateway``, a sensor ``--sample-key
DIR/sensor.<kind>.<id>/sample-keys.json``.

With --arm ROBOT (repeatable) it writes instead the key store of several arms behind one
``valter router --keystore DIR``: one CA, per process a certificate whose common name is
ROBOT.ROLE and a client config for the router (docs/deployment.md).

Exit codes: 0 written (``--json``: one JSON object naming the files; also when stdout
fails once the store is written: :func:`valter.entry.report_of_done_work`), 1 cannot write,
2 bad usage (including DIR already holding a key store without --force).
"""

from __future__ import annotations

import argparse
import json
import sys

from valter.entry import report_of_done_work

PROG = "valter keys init"
EPILOG = (
    "Exit codes: 0 written (also when stdout has gone by then: its report is only what was "
    "written), 1 cannot write, 2 bad usage (DIR holds keys and no --force)."
)
KEEP = "keep ca/ca-key.pem offline; copy each role's folder to the host that runs it"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "keys",
        help="generate a deployment's credentials, certificates and Zenoh configs",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=EPILOG,
    )
    sub = parser.add_subparsers(dest="keys_command", required=True, metavar="ACTION")
    init = sub.add_parser(
        "init",
        help="write a new key store into DIR",
        description="Generate the credentials of one deployment into DIR.",
        epilog=EPILOG,
    )
    init.add_argument("dir", metavar="DIR", help="folder to write (created if missing)")
    init.add_argument("--robot", default="puma", help="robot name in the keys (default: puma)")
    init.add_argument(
        "--sensor",
        action="append",
        metavar="KIND/ID",
        help="a sensor allowed to publish (repeatable; default: ultrasound/ultrasound0)",
    )
    init.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="NAME",
        help="host name or IP address the TLS certificates are also valid for (repeatable; "
        "localhost and 127.0.0.1 always are): an IP address or an RFC 1123 host name of at "
        "most 253 characters, no wildcard",
    )
    init.add_argument(
        "--days", type=int, default=365, help="certificate validity in days (default: 365)"
    )
    init.add_argument(
        "--arm",
        action="append",
        default=[],
        metavar="ROBOT",
        help="several arms behind one `valter router` (repeatable; replaces --robot): one "
        "CA, a certificate of common name ROBOT.ROLE per process, client configs for "
        "the router (docs/deployment.md)",
    )
    init.add_argument(
        "--router",
        default="tls/127.0.0.1:7447",
        metavar="ENDPOINT",
        help="with --arm: the router's endpoint the clients connect to (default: "
        "tls/127.0.0.1:7447; give --host for its name)",
    )
    init.add_argument("--force", action="store_true", help="replace a key store already in DIR")
    init.add_argument("--json", action="store_true", help="print a JSON object of what was written")
    init.set_defaults(func=run_init)


def run_init(args: argparse.Namespace) -> int:
    from valter.security.keystore import init_keystore

    if not 1 <= args.days <= 3650:
        print(f"{PROG}: --days {args.days}; allowed: 1..3650", file=sys.stderr)
        return 2
    if args.arm:
        return _init_router(args)
    deployment = _made(init_keystore, args, args.robot)
    if isinstance(deployment, int):
        return deployment
    roles = {u: str(deployment.role_dir(u)) for u in deployment.users}
    with report_of_done_work(PROG):
        if args.json:
            print(
                json.dumps({"dir": str(deployment.root), "robot": deployment.robot, "roles": roles})
            )
        else:
            print(f"wrote the key store of robot {deployment.robot!r} into {deployment.root}/:")
            for user, folder in roles.items():
                print(f"  {user:<32} {folder}/zenoh.json5")
            print(KEEP)
    return 0


def _made(make, args: argparse.Namespace, who, **extra):
    """The key store ``make`` writes into ``--dir`` for ``who`` (a robot, or arms) with the
    ``--sensor``, ``--host``, ``--days`` and ``--force`` given, or the exit code after
    saying why it could not (2 for bad usage, 1 otherwise)."""
    from valter.security.keystore import KeystoreError

    sensors = args.sensor or ["ultrasound/ultrasound0"]
    try:
        return make(
            args.dir, who, sensors, hosts=args.host, days=args.days, force=args.force, **extra
        )
    except KeystoreError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2 if exc.usage else 1


def _init_router(args: argparse.Namespace) -> int:
    from valter.security.router_keys import ROUTER, init_router_keystore

    deployment = _made(init_router_keystore, args, args.arm, router=args.router)
    if isinstance(deployment, int):
        return deployment
    roles = {u: str(deployment.role_dir(u)) for u in [ROUTER, *deployment.users()]}
    with report_of_done_work(PROG):
        if args.json:
            arms = list(deployment.arms)
            print(json.dumps({"dir": str(deployment.root), "arms": arms, "roles": roles}))
        else:
            arms = ", ".join(deployment.arms)
            print(f"wrote the router key store of arms {arms} into {deployment.root}/:")
            print(f"  valter router --keystore {deployment.root}")
            for user, folder in roles.items():
                if user != ROUTER:
                    print(f"  {user:<40} --zenoh-config {folder}/zenoh.json5")
            print(KEEP)
    return 0
