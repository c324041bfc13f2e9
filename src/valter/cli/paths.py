"""``valter paths``: write a cylinder scan path as a VAL-II program (see valter.paths).

Exit codes: 0 written; 1 the cylinder is out of the PUMA 560's reach (the message says
why); 2 bad usage or an invalid value.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from valter.argv import add_field
from valter.cli.plan_common import EXIT_OK, EXIT_PROBLEM, CliError, guarded
from valter.schema import Int


def _triple(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not three numbers X,Y,Z: {text!r}") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"need three numbers X,Y,Z (mm), got {len(values)}")
    return values  # type: ignore[return-value]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "paths",
        help="write a cylinder scan (alternating circles or a spiral) as a VAL-II program",
        description=(
            "Write the scan of an upright cylinder as a VAL-II program with its locations: "
            "'circles' (uniformly spaced rings in alternating directions, the seed's working "
            "path) or 'spiral' (continuous, T beyond 180: the controller unwinds it). "
            "Geometry: docs/val2-subset.md, 'Cylinder scans'."
        ),
        epilog="Exit codes: 0 written, 1 cylinder out of reach, 2 bad usage or value.",
    )
    parser.add_argument("kind", choices=("circles", "spiral"), help="the scan path")
    parser.add_argument(
        "--base", type=_triple, default=(500.0, 150.0, 200.0), metavar="X,Y,Z",
        help="base centre of the cylinder, mm in WORLD (default 500,150,200)",
    )  # fmt: skip
    parser.add_argument("--radius", type=float, default=40.0, help="mm (default 40)")
    parser.add_argument("--height", type=float, default=200.0, help="mm (default 200)")
    # bounded so that a typo cannot ask for a program no controller could hold
    add_field(parser, "--count", Int(1, 1000), "rings (circles) or turns (spiral)", default=4)
    add_field(parser, "--points", Int(3, 3600), "via-points per ring or turn", default=24)
    parser.add_argument("--standoff", type=float, default=20.0, help="probe standoff, mm")
    parser.add_argument("--speed", type=float, default=20.0, help="program SPEED, percent")
    parser.add_argument(
        "--alter-mode", type=int, default=None, metavar="M",
        help="wrap the scan in ALTON M ... ALTOFF (V+ bits: 1 cumulative, 2 WORLD)",
    )  # fmt: skip
    parser.add_argument("--output", "-o", type=Path, help="write the program here (default stdout)")
    parser.add_argument(
        "--json", action="store_true",
        help="print name, tool, beam direction, points and program text as JSON",
    )  # fmt: skip
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return guarded(lambda: _write(args), "valter paths", "the cylinder is out of reach")


def _write(args: argparse.Namespace) -> int:
    from valter.paths import BEAM_TOOL, Cylinder, circles_program, spiral_program

    cylinder = Cylinder(args.base, args.radius, args.height)
    common = {"standoff_mm": args.standoff, "speed": args.speed, "alter_mode": args.alter_mode}
    if args.kind == "circles":
        scan = circles_program(cylinder, rings=args.count, points_per_circle=args.points, **common)
    else:
        scan = spiral_program(cylinder, turns=args.count, points_per_turn=args.points, **common)
    if args.output is not None:
        try:
            args.output.write_text(scan.text, encoding="ascii")
        except OSError as exc:
            raise CliError(f"cannot write {args.output}: {exc.strerror}", EXIT_PROBLEM) from None
    if args.json:
        print(
            json.dumps(
                {
                    "name": scan.name,
                    "file": str(args.output) if args.output else None,
                    "tool": scan.tool.as_tuple(),
                    "beam_tool": BEAM_TOOL,
                    "points": [p.as_tuple() for p in scan.points],
                    "phi_deg": scan.phi_deg,
                    "text": scan.text,
                }
            )
        )
    elif args.output is None:
        sys.stdout.write(scan.text)
    return EXIT_OK
