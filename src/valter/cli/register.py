"""``valter register PART``: where the real part is, measured by probing it.

A short probing scan (``DIR/register.v2``: three coarse rings around the rod, or a coarse
raster over a mesh part's region) runs in ``valter-emulator`` (lockstep) with ALTER on; the
simulated ultrasound probe (``valter-sensor-ultrasound``) measures the REAL part, the
nominal one moved by ``--true-offset`` and ``--true-tilt``; ``valter-gateway`` answers
every cycle with no correction and records the run (``DIR/register.mcap``). The fit uses
only what the recording holds (joint feedback, the TOOL, the measured standoff along the
beam: :func:`valter.planning.probing.recorded_points`), never the emulator's truth. With
``--recording FILE`` no process runs and the points come from that gateway recording
(any ALTER run of the part, e.g. a demo's).

PART is ``cylinder`` (the demo's rod, or ``--workpiece``) or a model file (STL/OBJ/PLY,
placed by ``--at``/``--yaw``). The rod's fit gives the shift of its axis across it, the
tilt of the axis and the radius (docs/sensing.md, eq. S4); a mesh part's gives its 6-DoF
pose (point-to-plane ICP, docs/planning.md). Directions the part's shape and the probing
pattern cannot determine are named, not given a number (the rod's roll about its axis
and shift along it, always).

Writes into ``--out`` (default ``register-out/``; new, empty, or a previous run's):
``registration.json`` (the fit; ``rotation`` and ``translation_mm`` map the nominal part
onto the real one, ``p -> R p + t``, WORLD mm, and ``workpiece``, the registered part),
``workpiece.json`` (the registered part alone: give it as ``--workpiece @DIR/workpiece.json``
to ``valter-gateway`` and ``valter cscan``), and with ``--path PLAN.json`` (from ``valter
plan ... --format json``) ``moved.json`` and ``moved.v2``: that plan moved onto the real
part (``--alter-mode`` as for ``valter plan``; a rod's rings rolled about its axis so their
T still sweeps exactly [-180, 180], :meth:`CylinderRegistration.move`). Prints
registration.json.

Exit codes: 0 registered (also when stdout has gone by the end); 1 a process failed, a
model or recording that cannot be used, too few points, no fit; 2 bad usage or an invalid
value.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from valter.argv import add_field, check_out_folder
from valter.cli.plan_common import (
    EXIT_OK,
    EXIT_PROBLEM,
    CliError,
    add_placement,
    floats,
    guarded,
    load_path,
)
from valter.entry import report_of_done_work
from valter.schema import Float

PROG = "valter register"
DEFAULT_OUT = Path("register-out")
LABEL = "register"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "register",
        help="measure where the real part is: probe it through the emulator, fit its pose",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("part", help="'cylinder' (the rod) or a model file, STL/OBJ/PLY in mm")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (register-out/)")
    p.add_argument(
        "--workpiece", metavar="JSON|@FILE",
        help="the nominal rod, as for valter-gateway (default: the demo's, base 500,150,200, "
        "radius 40, height 200 mm)",
    )  # fmt: skip
    add_placement(p)
    p.add_argument(
        "--tilt", type=float, default=30.0,
        help="mesh part: the probe holder's lean, as for `valter plan mesh` (default 30)",
    )  # fmt: skip
    add_probe_index(p)
    p.add_argument("--recording", type=Path, help="fit from this gateway recording; run nothing")
    sim = p.add_argument_group("the simulated real part (what the probe measures)")
    sim.add_argument(
        "--true-offset", type=floats(3, "X,Y,Z"), default=(0.0, 0.0, 0.0), metavar="X,Y,Z",
        help="the real part's shift from the nominal, WORLD mm (default 0,0,0)",
    )  # fmt: skip
    sim.add_argument(
        "--true-tilt", type=floats(2, "AX,AY"), default=(0.0, 0.0), metavar="AX,AY",
        help="its tilt about WORLD X then Y, deg, about the rod's base centre or the mesh's "
        "centroid (default 0,0)",
    )  # fmt: skip
    sim.add_argument("--noise-mm", type=float, default=0.02, help="probe range noise (0.02)")
    sim.add_argument("--seed", type=int, default=1, help="probe noise seed (default 1)")
    fit = p.add_argument_group("the fit")
    fit.add_argument(
        "--max-std", type=float, default=0.05,
        help="a direction whose standard deviation exceeds this (mm) is unobservable (0.05)",
    )  # fmt: skip
    fit.add_argument("--path", type=Path, help="a planned path (JSON) to move onto the part")
    fit.add_argument(
        "--alter-mode", type=int, default=3, metavar="M",
        help="ALTON mode of moved.v2's scanning runs (default 3: cumulative WORLD)",
    )  # fmt: skip
    p.set_defaults(func=run)


#: the probing raster's pass spacing: under a millimetre the raster of a 200 mm part has
#: hundreds of passes
PROBE_INDEX = Float(1.0, 1000.0, "mm")


def add_probe_index(p: argparse.ArgumentParser) -> None:
    """``--probe-index``: the mesh probing raster's pass spacing (mm)."""
    from valter.planning.probing import MESH_INDEX_MM

    add_field(
        p, "--probe-index", PROBE_INDEX,
        "mesh part: the probing raster's pass spacing (wider is quicker, with fewer points "
        "to fit)", default=MESH_INDEX_MM, metavar="MM",
    )  # fmt: skip


def _nominal(args: argparse.Namespace):
    """The nominal part: a valter.workpiece.Cylinder or a MeshWorkpiece (WORLD)."""
    from valter.planning.mesh_workpiece import MeshWorkpiece
    from valter.sensors.ultrasound import load_workpiece
    from valter.workpiece import Cylinder

    if args.part == "cylinder":
        part = load_workpiece(args.workpiece or json.dumps(DEMO_ROD))
        if not isinstance(part, Cylinder):
            raise ValueError(f"--workpiece {args.workpiece[:80]}: not a cylinder")
        return part
    if args.workpiece is not None:
        raise ValueError("--workpiece is for PART 'cylinder'; a model file is placed by --at/--yaw")
    return MeshWorkpiece.load(Path(args.part).resolve(), args.at, args.yaw)


#: The demo's nominal rod (valter.cli.demo), WORLD mm.
DEMO_ROD = {"type": "cylinder", "base_mm": [500.0, 150.0, 200.0], "axis": [0.0, 0.0, 1.0],
            "radius_mm": 40.0, "height_mm": 200.0}  # fmt: skip


def probing_path(part, args: argparse.Namespace):
    from valter.planning import probing
    from valter.planning.raster import RasterSettings, Selection, raster_path

    if args.part == "cylinder":
        return probing.cylinder_probing_path(part), None
    settings = RasterSettings(
        index_mm=args.probe_index, step_mm=probing.MESH_STEP_MM, tilt_deg=args.tilt
    )
    plan = raster_path(part, Selection(args.cone_axis, args.cone), settings, name="PROBE")
    return plan.path, plan.selected


def check_out(out: Path) -> None:
    check_out_folder(out, (out / "keys" / "deployment.json", out / "registration.json"))


def lockstep_run(
    out: Path, label: str, path, nominal, true, noise_mm: float, seed: int, correct: bool
) -> Path:
    """Run ``path``'s program (ALTER cumulative WORLD over its scanning runs) with the
    emulator in lockstep, the probe measuring ``true`` and the gateway correcting (or, not
    ``correct``, answering zero) and recording: the demo's processes
    (:func:`valter.cli.demo_processes.one_run`). Writes ``out/LABEL.v2``, ``LABEL.mcap`` and
    ``LABEL-truth.npz`` (the emulator's truth, for evaluation only); returns the
    recording."""
    from valter.cli.demo_processes import DemoError, one_run
    from valter.cli.demo_scenario import deployment_keys, gateway_key_args
    from valter.planning.export import program_text

    program = out / f"{label}.v2"
    program.write_text(program_text(path, alter_mode=3))
    keys = deployment_keys(out)
    scenario = {
        "program": program, "name": path.name,
        "tool": ",".join(f"{v:g}" for v in path.tool.as_tuple()),
        "beam": ",".join(f"{v:g}" for v in path.beam_tool),
        "workpiece": json.dumps(nominal.to_dict()), "flawed": json.dumps(true.to_dict()),
        # no "caps": the scan is planned (or moved) onto the part, so the corrections stay
        # small and the processes' default caps and limits hold
        "keys": keys, "gateway_keys": gateway_key_args(keys),
    }  # fmt: skip
    run_args = argparse.Namespace(
        out=out, clock="lockstep", baud=38400, feedback_joints=6, reply_lead=None,
        offset_mm=0.0, tilt_deg=0.0, noise_mm=noise_mm, dropout=0.0, seed=seed,
        estimator="auto",
    )  # fmt: skip
    try:
        one_run(label, scenario, run_args, correct=correct, total=None)
    except DemoError as exc:
        raise CliError(str(exc), EXIT_PROBLEM) from None
    return out / f"{label}.mcap"


def fit_part(part, region, points, args: argparse.Namespace) -> tuple[Any, dict, Any]:
    """The fit, its report and the registered part."""
    from valter.planning.probing import register_cylinder
    from valter.planning.raster import Selection, unoccluded
    from valter.planning.registration import RegistrationError
    from valter.planning.registration import register as register_mesh

    if args.part == "cylinder":
        try:
            fit = register_cylinder(part, points, args.noise_mm, args.max_std)
        except ValueError as exc:
            raise CliError(f"no fit: {exc}", EXIT_PROBLEM) from None
        return fit, fit.to_dict(), fit.fit.cylinder
    if region is None:
        region = unoccluded(part, Selection(args.cone_axis, args.cone).faces(part))
    try:
        fit = register_mesh(
            part, points, region=region, noise_mm=args.noise_mm, max_std_mm=args.max_std
        )
    except RegistrationError as exc:
        raise CliError(f"no fit: {exc}", EXIT_PROBLEM) from None
    report = {"part": "mesh", **fit.to_dict(), "rotation": fit.rotation.tolist()}
    return fit, report, part.transformed(fit.rotation, fit.translation_mm)


def write_registration(out: Path, report: dict, recording: Path, registered) -> dict:
    """Write ``out/registration.json`` (the fit's report with the recording it came from and
    the registered part) and ``out/workpiece.json`` (the registered part alone); returns the
    report as written."""
    report = {**report, "recording": str(recording), "workpiece": registered.to_dict()}
    _write(out / "registration.json", json.dumps(report, indent=1) + "\n")
    _write(out / "workpiece.json", json.dumps(registered.to_dict()) + "\n")
    return report


def _write(file: Path, text: str) -> None:
    try:
        file.write_text(text)
    except OSError as exc:
        raise CliError(f"cannot write {file}: {exc.strerror}", EXIT_PROBLEM) from None


def run(args: argparse.Namespace) -> int:
    from valter.children import Stopped, signals_raise

    try:
        with signals_raise():
            return guarded(lambda: _run(args), PROG)
    except Stopped as stop:
        print(f"{PROG}: {stop}; every process it started is stopped", file=sys.stderr)
        return 128 + stop.signum


def _run(args: argparse.Namespace) -> int:
    from valter.planning.export import path_to_dict, program_text
    from valter.planning.probing import recorded_points
    from valter.planning.registration import move_path

    if not args.noise_mm > 0:
        raise ValueError(f"--noise-mm {args.noise_mm}; allowed: > 0 mm (the fit's weights)")
    if args.alter_mode not in (0, 1, 2, 3):
        raise ValueError(f"--alter-mode {args.alter_mode}; allowed 0..3")
    plan = load_path(args.path) if args.path is not None else None
    check_out(args.out)
    part = _nominal(args)
    args.out.mkdir(parents=True, exist_ok=True)
    region = None
    recording = args.recording
    if recording is None:
        path, region = probing_path(part, args)
        true = part.displaced(args.true_offset, args.true_tilt)
        recording = lockstep_run(
            args.out, LABEL, path, part, true, args.noise_mm, args.seed, correct=False
        )
    try:
        points, _ = recorded_points(recording)
    except (OSError, ValueError) as exc:
        raise CliError(f"{recording}: {exc}", EXIT_PROBLEM) from None
    fit, report, registered = fit_part(part, region, points, args)
    report = write_registration(args.out, report, recording, registered)
    if plan is not None:
        moved = fit.move(plan) if args.part == "cylinder" else move_path(plan, fit)
        _write(args.out / "moved.json", json.dumps(path_to_dict(moved), indent=1) + "\n")
        _write(args.out / "moved.v2", program_text(moved, alter_mode=args.alter_mode))
    with report_of_done_work(PROG):  # also in registration.json
        print(json.dumps(report))
    return EXIT_OK
