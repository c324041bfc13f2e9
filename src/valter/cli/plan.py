"""``valter plan``: plan a scan from the work piece's model, check it, export it.

Actions: cylinder (alternating rings or a spiral around an upright rod), mesh (a raster
over a region of an STL/OBJ/PLY model), check (the worst margins of a planned path; exit 1
if it cannot run), register (fit the real part's pose to measured surface points), parts
(write the shipped test parts). See docs/planning.md.

Exit codes: 0 ok; 1 a runtime problem (the path cannot run, a model file cannot be read or
is not a surface, an empty selection, an unreachable path); 2 bad usage or an invalid value.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from valter.cli.plan_common import (
    EXIT_OK,
    EXIT_PROBLEM,
    PROG,
    CliError,
    add_placement,
    floats,
    guarded,
    load_path,
)


def _add_output(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", "-o", type=Path,
        help="write here (default stdout); the suffix .v2/.csv/.json/.mcap sets the format",
    )  # fmt: skip
    parser.add_argument(
        "--format", choices=("v2", "csv", "json", "mcap"),
        help="VAL-II program (default), CSV of the via-points, JSON (what `check` reads) or "
        "MCAP (a foxglove.PosesInFrame channel /plan/path, needs --out)",
    )  # fmt: skip
    parser.add_argument(
        "--alter-mode", type=int, default=None, metavar="M",
        help="wrap each run of scanning moves in ALTON M ... ALTOFF (V+ bits: 1 cumulative, "
        "2 WORLD)",
    )  # fmt: skip
    parser.add_argument(
        "--config", default="",
        help="arm configuration keywords for the program, e.g. RIGHTY,ABOVE,FLIP "
        "(default: the planner's)",
    )  # fmt: skip
    parser.add_argument("--name", help="program name (default from the scheme)")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "plan",
        help="plan, check and export scan paths from work piece models",
        description=__doc__.split("\n\n")[1],
        epilog="Exit codes: 0 ok, 1 runtime problem (path cannot run, bad model, empty "
        "selection, unreachable), 2 bad usage.",
    )
    sub = parser.add_subparsers(dest="plan_command", required=True, metavar="ACTION")

    cyl = sub.add_parser(
        "cylinder",
        help="alternating rings (the seed's scheme) or a spiral around an upright rod",
        description="Plan a scan of an upright cylinder with the probe normal to its surface "
        "(geometry: docs/val2-subset.md, 'Cylinder scans'). 'rings' never commands an angle "
        "past +-180; 'spiral' does, and `valter plan check` refuses it.",
        epilog="Exit codes: 0 written, 1 out of reach or too fast, 2 bad usage or value.",
    )
    cyl.add_argument("--scheme", choices=("rings", "spiral"), default="rings")
    cyl.add_argument(
        "--base", type=floats(3, "X,Y,Z"), default=(500.0, 150.0, 200.0), metavar="X,Y,Z",
        help="base centre of the rod, mm in WORLD (default 500,150,200)",
    )  # fmt: skip
    cyl.add_argument("--radius", type=float, default=40.0, help="mm (default 40)")
    cyl.add_argument("--height", type=float, default=200.0, help="mm (default 200)")
    cyl.add_argument("--standoff", type=float, default=20.0, help="probe face to surface, mm")
    cyl.add_argument(
        "--index", type=float, default=10.0, help="ring spacing (spiral: pitch), mm (default 10)"
    )
    cyl.add_argument(
        "--step", type=float, default=10.0, help="via-point spacing on the surface, mm"
    )
    cyl.add_argument(
        "--surface-speed", type=float, default=20.0, help="beam spot speed, mm/s (default 20)"
    )
    _add_output(cyl)
    cyl.set_defaults(func=run_cylinder)

    mesh = sub.add_parser(
        "mesh",
        help="raster (boustrophedon) over a selected region of an STL/OBJ/PLY model",
        description="Plan a raster over the faces of a mesh model (mm) whose normal lies in "
        "a cone and whose centroid lies in an optional box: passes --index apart along the "
        "heading, alternating, the probe --standoff from the surface along its normal "
        "smoothed over --footprint, lead-in/out, lifts over holes and edges. Prints the "
        "coverage; see docs/planning.md.",
        epilog="Exit codes: 0 written, 1 bad model file, empty selection, coverage below "
        "--min-coverage, 2 bad usage or value.",
    )
    mesh.add_argument("model", type=Path, help="the part's model, STL/OBJ/PLY in mm")
    add_placement(mesh)
    mesh.add_argument(
        "--box", type=floats(6, "X0,Y0,Z0,X1,Y1,Z1"), metavar="X0,Y0,Z0,X1,Y1,Z1",
        help="select only faces whose centroid lies in this WORLD box, mm",
    )  # fmt: skip
    mesh.add_argument("--standoff", type=float, default=20.0, help="probe face to surface, mm")
    mesh.add_argument("--index", type=float, default=8.0, help="pass spacing, mm (default 8)")
    mesh.add_argument("--step", type=float, default=5.0, help="via-point spacing, mm (5)")
    mesh.add_argument("--surface-speed", type=float, default=20.0, help="mm/s (default 20)")
    mesh.add_argument(
        "--footprint", type=float, default=5.0,
        help="probe footprint radius, mm: normal smoothing and coverage (default 5)",
    )  # fmt: skip
    mesh.add_argument("--lead", type=float, default=10.0, help="lead-in/out length, mm (10)")
    mesh.add_argument("--lift", type=float, default=30.0, help="lift over gaps, mm (30)")
    mesh.add_argument("--probe", type=float, default=150.0, help="holder length, mm (150)")
    mesh.add_argument(
        "--tilt", type=float, default=30.0, help="beam's lean from the flange approach, deg (30)"
    )
    mesh.add_argument(
        "--heading", type=floats(3, "X,Y,Z"), metavar="X,Y,Z",
        help="pass direction (default: horizontal, from the robot's base to the region)",
    )  # fmt: skip
    mesh.add_argument("--coverage-png", type=Path, help="write the coverage picture here")
    mesh.add_argument(
        "--min-coverage", type=float, default=0.0, metavar="F",
        help="exit 1 if less than this fraction of the selected area is covered (0..1)",
    )  # fmt: skip
    _add_output(mesh)
    mesh.set_defaults(func=run_mesh)

    parts = sub.add_parser(
        "parts",
        help="write the shipped test parts (curved panel with a hole, pipe elbow, blade)",
        description="Write the test parts made by valter.planning.parts, in mm, each in its "
        "own frame with the origin on the table plane.",
        epilog="Exit codes: 0 written, 1 cannot write, 2 bad usage.",
    )
    parts.add_argument("--out", "-o", type=Path, required=True, help="directory")
    parts.add_argument("--format", choices=("stl", "obj", "ply"), default="stl")
    parts.set_defaults(func=run_parts)

    from valter.cli.plan_e2e import add_parser as add_e2e
    from valter.cli.plan_register import add_parser as add_register

    add_register(sub)
    add_e2e(sub)

    check = sub.add_parser(
        "check",
        help="table of the worst margins of a planned path; exit 1 if it cannot run",
        description="Check a planned path (the JSON of `valter plan ... --format json`) along "
        "its interpolated moves: reach in one configuration, joint-limit margins, singularity "
        "distances, joint speeds, O/A/T past +-180 and (unless --no-collision) the clearance "
        "of the arm and probe holder to the part and the table.",
        epilog="Exit codes: 0 the path can run, 1 it cannot (the table says why) or the file "
        "cannot be read, 2 bad usage.",
    )
    check.add_argument("path", type=Path, help="planned path, JSON")
    check.add_argument("--config", default="", help="configuration keywords (default: the path's)")
    check.add_argument(
        "--no-wrist-limits", action="store_true",
        help="no limits on joints 4-6 (the seed's arm has none)",
    )  # fmt: skip
    check.add_argument("--json", action="store_true", help="print the report as JSON")
    check.add_argument(
        "--no-collision", action="store_true", help="skip the clearance to the part and table"
    )
    check.add_argument(
        "--table-z", type=float, metavar="Z",
        help="table top, mm in WORLD (default: the part's lowest point)",
    )  # fmt: skip
    check.add_argument("--no-table", action="store_true", help="no table in the scene")
    check.add_argument(
        "--min-clearance", type=float, default=5.0,
        help="least clearance of the arm and holder, mm (default 5)",
    )  # fmt: skip
    check.set_defaults(func=run_check)
    parser.set_defaults(func=lambda args: args.func(args))


def _write(args: argparse.Namespace, path) -> int:
    from valter.planning.export import render, write_mcap

    fmt = args.format
    if fmt is None:
        suffix = args.out.suffix.lower().lstrip(".") if args.out else ""
        fmt = suffix if suffix in ("csv", "json", "mcap") else "v2"
    if fmt == "mcap":
        if args.out is None:
            raise ValueError("--format mcap needs --out FILE")
        try:
            write_mcap(path, args.out)
        except OSError as exc:
            raise CliError(f"cannot write {args.out}: {exc.strerror}", EXIT_PROBLEM) from None
        print(f"{PROG}: wrote {args.out} (mcap, {len(path.points)} via-points)", file=sys.stderr)
        return EXIT_OK
    text = render(path, fmt, args.alter_mode)
    if args.out is None:
        sys.stdout.write(text)
        return EXIT_OK
    try:
        args.out.write_text(text, encoding="ascii")
    except OSError as exc:
        raise CliError(f"cannot write {args.out}: {exc.strerror}", EXIT_PROBLEM) from None
    print(f"{PROG}: wrote {args.out} ({fmt}, {len(path.points)} via-points)", file=sys.stderr)
    return EXIT_OK


def run_cylinder(args: argparse.Namespace) -> int:
    def body() -> int:
        from valter.paths import Cylinder
        from valter.paths.cylinder_scan import cylinder_scan

        if args.alter_mode is not None and args.alter_mode not in (0, 1, 2, 3):
            raise ValueError(f"alter_mode = {args.alter_mode}; allowed 0..3")
        path = cylinder_scan(
            Cylinder(args.base, args.radius, args.height),
            args.scheme,
            standoff_mm=args.standoff,
            index_mm=args.index,
            step_mm=args.step,
            surface_speed_mm_s=args.surface_speed,
            config=args.config or "FLIP",
            name=args.name,
        )
        return _write(args, path)

    return guarded(body)


def run_check(args: argparse.Namespace) -> int:
    def body() -> int:
        from valter.planning.check import check_path, format_table
        from valter.planning.collision import SceneError, scene_for

        path = load_path(args.path)
        scene = None
        if not args.no_collision:
            table = None if args.no_table else ("auto" if args.table_z is None else args.table_z)
            try:
                scene = scene_for(path.workpiece, table)
            except SceneError as exc:
                raise CliError(f"{exc} (or use --no-collision)", EXIT_PROBLEM) from None
        report = check_path(
            path, config=args.config, wrist_limits=not args.no_wrist_limits, scene=scene,
            min_clearance_mm=args.min_clearance,
        )  # fmt: skip
        if args.json:
            print(json.dumps(report.to_dict()))
        else:
            print(format_table(report))
        return EXIT_OK if report.ok else EXIT_PROBLEM

    return guarded(body)


def run_mesh(args: argparse.Namespace) -> int:
    def body() -> int:
        from valter.planning.coverage import coverage, coverage_png
        from valter.planning.mesh_workpiece import MeshWorkpiece
        from valter.planning.raster import RasterSettings, Selection, raster_path
        from valter.planning.reach import PathError

        if not 0.0 <= args.min_coverage <= 1.0:
            raise ValueError(f"--min-coverage {args.min_coverage}; allowed 0..1")
        if args.coverage_png is not None:
            from valter.argv import check_output_file

            check_output_file(args.coverage_png, "--coverage-png")  # before the planning
        selection = Selection(
            args.cone_axis, args.cone,
            args.box[:3] if args.box else None, args.box[3:] if args.box else None,
        )  # fmt: skip
        settings = RasterSettings(
            standoff_mm=args.standoff, index_mm=args.index, step_mm=args.step,
            surface_speed_mm_s=args.surface_speed, footprint_mm=args.footprint,
            lead_mm=args.lead, lift_mm=args.lift, probe_mm=args.probe, tilt_deg=args.tilt,
            heading=args.heading,
        )  # fmt: skip
        part = MeshWorkpiece.load(args.model, args.at, args.yaw)
        try:
            plan = raster_path(part, selection, settings, name=args.name or "RASTER",
                               config=args.config)  # fmt: skip
        except PathError as exc:
            raise CliError(f"unreachable, nothing written: {exc}", EXIT_PROBLEM) from None
        result = coverage(part, plan.selected, plan.path, args.footprint)
        print(
            f"{PROG}: {plan.runs} runs, {plan.lifts} lifts, {len(plan.path.points)} via-points; "
            f"coverage {100 * result.fraction:.1f} % of {result.selected_area_mm2:.0f} mm2 "
            f"selected",
            file=sys.stderr,
        )
        if args.coverage_png is not None:
            try:
                coverage_png(part, plan.selected, result, plan.path, args.coverage_png)
            except OSError as exc:
                raise CliError(f"cannot write {args.coverage_png}: {exc}", EXIT_PROBLEM) from None
        code = _write(args, plan.path)
        if result.fraction < args.min_coverage:
            print(f"{PROG}: coverage {result.fraction:.3f} is below --min-coverage "
                  f"{args.min_coverage:g}", file=sys.stderr)  # fmt: skip
            return EXIT_PROBLEM
        return code

    return guarded(body)


def run_parts(args: argparse.Namespace) -> int:
    from valter.planning.parts import write_parts

    try:
        for path in write_parts(args.out, args.format):
            print(path)
    except OSError as exc:
        print(f"{PROG}: cannot write the parts into {args.out}: {exc}", file=sys.stderr)
        return EXIT_PROBLEM
    return EXIT_OK
