"""``valter kin``: PUMA 560 forward and inverse kinematics in VAL-II locations.

``valter kin fk J1 J2 J3 J4 J5 J6`` prints ``X Y Z O A T`` of the tool point (mm, degrees,
WORLD = DH base frame) for joint angles in degrees (DH convention); joints outside their
limits are an error. ``valter kin ik X Y Z O A T`` prints the joint solution for a
configuration (default RIGHTY,ABOVE,NOFLIP) or, with ``--all``, every valid one, one per
line as ``CONFIG J1 J2 J3 J4 J5 J6``. ``--tool X,Y,Z,O,A,T`` applies a TOOL transform.
Negative numbers work as they are (``valter kin fk 0 -45 ...``); a negative number written
with an exponent needs ``--`` before the numbers, after all options
(``valter kin fk --json -- -1e-3 0 0 0 30 0``).

Exit codes: 0 ok; 1 an unreachable or singular location, or a joint limit (a one-line
message on stderr); 2 bad usage: a wrong count, an unknown option or keyword, or a number
that is not one or not finite (NaN, inf), in the arguments or ``--tool``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

PROG = "valter kin"
#: largest --tool component (mm, degrees), the emulator's bound on its --tool
TOOL_LIMIT = 10_000.0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "kin",
        help="PUMA 560 forward/inverse kinematics in VAL-II X Y Z O A T",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    kin = parser.add_subparsers(dest="kin_command", required=True, metavar="{fk,ik}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--tool",
        metavar="X,Y,Z,O,A,T",
        help="TOOL transform of the tool point (mm, degrees; each within +-10000)",
    )
    common.add_argument("--json", action="store_true", help="print one JSON object")
    common.add_argument(
        "--no-wrist-limits", action="store_true", help="no limits on joints 4-6 (the seed's arm)"
    )
    fk = kin.add_parser(
        "fk",
        parents=[common],
        help="joints (degrees) -> X Y Z O A T",
        description="Print X Y Z O A T (mm, degrees) of the tool point for joints J1..J6 "
        "(degrees, DH convention). Exit codes: 0 ok, 1 joint limit, 2 usage (including a "
        "number that is not one or not finite).",
    )
    fk.add_argument("joints", nargs=6, metavar="J", help="joint angles J1 .. J6 in degrees")
    fk.set_defaults(func=run_fk)
    ik = kin.add_parser(
        "ik",
        parents=[common],
        help="X Y Z O A T -> joints (degrees)",
        description="Print the joint solution(s) (degrees) putting the tool point at "
        "X Y Z O A T (mm, degrees, WORLD). Exit codes: 0 ok, 1 unreachable, singular or "
        "beyond the joint limits, 2 usage (including a number that is not one or not "
        "finite).",
    )
    ik.add_argument("location", nargs=6, metavar="V", help="X Y Z (mm) O A T (degrees)")
    ik.add_argument(
        "--config",
        default="",
        metavar="KEYWORDS",
        help="e.g. RIGHTY,ABOVE,NOFLIP (any subset; default RIGHTY,ABOVE,NOFLIP)",
    )
    ik.add_argument("--all", action="store_true", help="print every valid solution (up to 8)")
    ik.set_defaults(func=run_ik)


class _Problem(Exception):
    """A one-line message for stderr and its exit code."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


def _numbers(words: list[str], names: list[str]) -> list[float]:
    values = []
    for name, word in zip(names, words, strict=True):
        try:
            value = float(word)
        except ValueError:
            raise _Problem(f"{name} is not a number: {word!r}", 2) from None
        if not math.isfinite(value):
            raise _Problem(f"{name} must be finite, got {word!r}", 2)
        values.append(value)
    return values


def _arm(args: argparse.Namespace):  # -> Puma560, imported lazily
    from valter.kinematics import Location, Puma560

    tool = None
    if args.tool is not None:
        try:
            tool = Location.parse(args.tool)
        except ValueError as error:
            raise _Problem(f"--tool: {error}", 2) from None
        if any(abs(v) > TOOL_LIMIT for v in tool.as_tuple()):
            raise _Problem(
                f"--tool {args.tool}; allowed: each of X,Y,Z,O,A,T in "
                f"[-{TOOL_LIMIT:g}, {TOOL_LIMIT:g}] (mm, degrees; as valter-emulator --tool)",
                2,
            )
    return Puma560(tool=tool, wrist_limits=not args.no_wrist_limits)


def _report(args: argparse.Namespace, body) -> int:
    from valter.kinematics import KinematicsError

    try:
        return body()
    except _Problem as problem:
        print(f"{PROG} {args.kin_command}: {problem}", file=sys.stderr)
        return problem.code
    except KinematicsError as error:
        print(f"{PROG} {args.kin_command}: {error}", file=sys.stderr)
        return 1


def _joints_text(q) -> str:
    return " ".join(f"{round(float(v), 3) + 0.0:.3f}" for v in q)  # + 0.0: no "-0.000"


def run_fk(args: argparse.Namespace) -> int:
    def body() -> int:
        q = _numbers(args.joints, [f"J{i}" for i in range(1, 7)])
        arm = _arm(args)
        arm.check_limits(q)
        loc = arm.fk(q)
        if args.json:
            payload = {
                "location": dict(zip("xyzoat", loc.as_tuple(), strict=True)),
                "joints_deg": q,
                "config": str(arm.config_of(q)),
                "singularity_distances": arm.singularity_distances(q),
            }
            print(json.dumps(payload))
        else:
            print(loc.format())
        return 0

    return _report(args, body)


def run_ik(args: argparse.Namespace) -> int:
    from valter.kinematics import ArmConfig, Location

    def body() -> int:
        try:
            config = ArmConfig.parse(args.config)
        except ValueError as error:
            raise _Problem(f"--config: {error}", 2) from None
        loc = Location(*_numbers(args.location, ["X", "Y", "Z", "O", "A", "T"]))
        arm = _arm(args)
        solutions = arm.ik_all(loc) if args.all else [(config, arm.ik(loc, config))]
        if args.json:
            payload = {
                "location": dict(zip("xyzoat", loc.as_tuple(), strict=True)),
                "solutions": [
                    {"config": str(c), "joints_deg": [float(v) for v in q]} for c, q in solutions
                ],
            }
            print(json.dumps(payload))
        else:
            for c, q in solutions:
                print(f"{c!s:<20} {_joints_text(q)}")
        return 0

    return _report(args, body)
