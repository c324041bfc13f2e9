"""The ``valter`` command: the project's tools, one sub-command per module.

Each module ``valter.cli.<name>`` listed in :data:`COMMANDS` provides
``register(subparsers)``, which adds its parser and sets ``func`` (taking the parsed
arguments, returning the exit code). Modules keep heavy imports inside ``func`` so that
``valter --help`` stays fast.

Exit codes: 0 success, 1 the command ran and found a problem (it says which), or its
output could not be written (a closed pipe, a full disk: :mod:`valter.entry`; not a report
of files already written: :func:`valter.entry.report_of_done_work`), 2 bad usage (one line:
:class:`valter.argv.OneLineParser`).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from valter.entry import entry_point

COMMANDS: tuple[str, ...] = (
    "decode",
    "sensor",
    "kin",
    "paper",
    "paths",
    "plan",
    "register",
    "conformance",
    "demo",
    "report",
    "keys",
    "ros2",
    "router",
    "view",
    "cscan",
)


def build_parser() -> argparse.ArgumentParser:
    from valter.argv import OneLineParser

    parser = OneLineParser(
        prog="valter",
        description="Tools of the valter VAL-II ALTER gateway.",
        epilog="Exit codes: 0 success, 1 problem found (see the message), 2 bad usage.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"valter.cli.{name}").register(sub)
    return parser


@entry_point("valter")
def main(argv: list[str] | None = None) -> int:
    from valter.argv import join_negative_vectors

    args = build_parser().parse_args(join_negative_vectors(sys.argv[1:] if argv is None else argv))
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("valter: interrupted", file=sys.stderr)
        return 130
