"""``valter plan register``: fit the real part's pose to measured surface points.

Exit codes: 0 fitted; 1 a model or points file that cannot be used, or no fit; 2 bad usage.
See docs/planning.md, "Registration".
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from valter.cli.plan_common import (
    EXIT_OK,
    EXIT_PROBLEM,
    CliError,
    add_placement,
    guarded,
    load_path,
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    reg = subparsers.add_parser(
        "register",
        help="fit the real part's pose to measured surface points (point-to-plane ICP)",
        description="Fit the rigid motion that moves the model onto surface points measured "
        "on the real part (CSV x,y,z in mm, WORLD: probe face + measured standoff along the "
        "beam), with residuals, the standard deviation of each observable direction, and "
        "the directions the points cannot determine (named, not given a number). With "
        "--path, write that planned path moved with the part to --out.",
        epilog="Exit codes: 0 fitted, 1 bad model or points file or no fit, 2 bad usage.",
    )
    reg.add_argument("model", type=Path, help="the part's model, STL/OBJ/PLY in mm")
    reg.add_argument("points", type=Path, help="CSV of measured points x,y,z (mm, WORLD)")
    add_placement(reg)
    reg.add_argument("--noise", type=float, default=0.02, help="probe noise, mm (0.02)")
    reg.add_argument(
        "--max-std", type=float, default=0.05,
        help="a direction whose standard deviation exceeds this (mm) is unobservable",
    )  # fmt: skip
    reg.add_argument("--path", type=Path, help="a planned path (JSON) to move with the part")
    reg.add_argument("--out", "-o", type=Path, help="where the moved path goes (JSON)")
    reg.set_defaults(func=run_register)


#: Longest measured-points file read (bytes): ~400,000 points of ~40 characters a line.
MAX_POINTS_BYTES = 16 * 1_048_576


def _read_points(file: Path):
    import numpy as np

    from valter.argv import read_text_file

    try:
        text = read_text_file(file, MAX_POINTS_BYTES)  # /dev/zero is refused, not read forever
    except ValueError as exc:  # unreadable, too large, not UTF-8
        raise CliError(str(exc), EXIT_PROBLEM) from None
    rows = []
    for number, line in enumerate(text.splitlines(), 1):
        words = [w for w in line.replace(",", " ").split() if w]
        if not words or words[0].startswith("#") or (number == 1 and not _numeric(words[0])):
            continue
        if len(words) < 3 or not all(_numeric(w) for w in words[:3]):
            raise CliError(f"{file}, line {number}: need x,y,z in mm, got {line!r}", EXIT_PROBLEM)
        rows.append([float(w) for w in words[:3]])
    return np.array(rows)


def _numeric(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def run_register(args: argparse.Namespace) -> int:
    def body() -> int:
        from valter.planning.export import path_to_dict
        from valter.planning.mesh_workpiece import MeshWorkpiece
        from valter.planning.raster import Selection, unoccluded
        from valter.planning.registration import RegistrationError, move_path, register

        if args.path is not None and args.out is None:
            raise ValueError("--path needs --out for the moved path")
        part = MeshWorkpiece.load(args.model, args.at, args.yaw)
        region = unoccluded(part, Selection(args.cone_axis, args.cone).faces(part))
        points = _read_points(args.points)
        try:
            fit = register(
                part, points, region=region, noise_mm=args.noise, max_std_mm=args.max_std
            )
        except RegistrationError as exc:
            raise CliError(f"no fit: {exc}", EXIT_PROBLEM) from None
        print(json.dumps(fit.to_dict()))
        if args.path is not None:
            moved = move_path(load_path(args.path), fit)
            try:
                args.out.write_text(json.dumps(path_to_dict(moved), indent=1) + "\n")
            except OSError as exc:
                raise CliError(f"cannot write {args.out}: {exc.strerror}", EXIT_PROBLEM) from None
        return EXIT_OK

    return guarded(body)
