"""What the ``valter plan`` sub-commands share: exit codes, the error type, number-list
parsing, the error guard and reading a planned path (JSON)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

EXIT_OK, EXIT_PROBLEM, EXIT_USAGE = 0, 1, 2
PROG = "valter plan"


class CliError(Exception):
    """A message for stderr and the exit code to return."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


def floats(count: int, what: str):
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {count} numbers {what}: {text!r}") from None
        if len(values) != count:
            raise argparse.ArgumentTypeError(f"need {count} numbers {what}, got {len(values)}")
        return values

    return parse


def add_placement(parser: argparse.ArgumentParser) -> None:
    """``--at``, ``--yaw``, ``--cone-axis`` and ``--cone``: where a mesh model goes in WORLD
    and the region of it that is probed."""
    parser.add_argument(
        "--at", type=floats(3, "X,Y,Z"), default=(500.0, 0.0, 200.0), metavar="X,Y,Z",
        help="where the model's origin goes in WORLD, mm (default 500,0,200)",
    )  # fmt: skip
    parser.add_argument("--yaw", type=float, default=0.0, help="turn of the model about +Z, deg")
    parser.add_argument(
        "--cone-axis", type=floats(3, "X,Y,Z"), default=(0.0, 0.0, 1.0), metavar="X,Y,Z",
        help="select faces whose normal is near this WORLD direction (default 0,0,1)",
    )  # fmt: skip
    parser.add_argument("--cone", type=float, default=45.0, help="cone half-angle, deg (45)")


def guarded(body, prog: str = PROG, unreachable: str = "unreachable") -> int:
    """Run ``body`` (returns the exit code); print what it raises after ``prog``: a model or
    a region the planner cannot use, a :class:`CliError`'s code, a pose out of the arm's
    reach (after ``unreachable``): 1; an invalid value: 2."""
    from valter.kinematics import KinematicsError
    from valter.planning.errors import EmptySelectionError, ModelError

    try:
        return body()
    except (ModelError, EmptySelectionError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_PROBLEM
    except CliError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return exc.code
    except KinematicsError as exc:
        print(f"{prog}: {unreachable}: {exc}", file=sys.stderr)
        return EXIT_PROBLEM
    except ValueError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return EXIT_USAGE


def load_path(file: Path):
    from valter.argv import read_text_file
    from valter.planning.export import path_from_dict

    try:
        text = read_text_file(file)  # bounded: /dev/zero is refused, not read forever
    except ValueError as exc:  # unreadable, too large, not UTF-8
        raise CliError(str(exc), EXIT_PROBLEM) from None
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:  # deep nesting
        raise CliError(f"{file} is not a planned path (JSON): {exc}", EXIT_PROBLEM) from None
    try:
        return path_from_dict(data)
    except ValueError as exc:
        raise CliError(f"{file}: {exc}", EXIT_PROBLEM) from None
