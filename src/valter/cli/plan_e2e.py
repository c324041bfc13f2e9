"""``valter plan e2e PART``: a part's scan end to end in lockstep, with neither
registration nor ALTER, with registration only, and with both.

PART is a mesh model (a raster over its region) or ``cylinder``: the demo's rod with its
planted flaws (``--rings`` rings of 36 via-points, the gateway's cylinder estimator), whose
corrected run's C-scan (``valter cscan``) is written to ``DIR/cscan/`` and its flaws found
listed beside the planted ones. The scan is planned on the nominal part; the real part
is the nominal one moved by ``--true-offset``/``--true-tilt``. ``valter register``'s
probing run measures it (``DIR/register/``, with the ``registration.json`` and
``workpiece.json`` that ``valter register`` writes); then the planned program runs three times
with the emulator, the simulated probe and the real gateway (the demo's processes): as
planned with the gateway answering zero (neither), moved onto the registered part
answering zero (registration only), and moved with the gateway's ALTER corrections
(both). The true standoff error and incidence of each run's ALTER cycles over the
inspected region come from the emulator's truth (:mod:`valter.planning.evaluate`,
evaluation only). Prints the table and writes ``DIR/e2e.json`` (the three runs' figures,
the registration's report under ``fit``).

A mesh part with planted flaws (``<model>.flaws.json`` beside the model, as ``valter plan
parts`` writes the panel's; :mod:`valter.flaws`) has them in the real part only (the
gateway's nominal part has none); the corrected run's C-scan over the raster (``valter
cscan``, ``DIR/cscan/``) is compared with them (evaluation only): ``e2e.json`` holds
``flaws_planted``, ``flaws_found`` (in the registered part's model frame, as the C-scan
maps them), ``cscan`` (the found flaws moved onto the real part through the emulator's
truth and matched: counts found / missed / false and each planted flaw's match) and
``cscan_registered_frame`` (matched where the C-scan put them: off by what the
registration could not observe, e.g. the panel's shift along its straight axis), the
table a line with the counts.

Exit codes: 0 ran (figures in e2e.json), 1 a process failed or a model or plan that cannot
be used, 2 bad usage.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from valter.cli.plan_common import EXIT_OK, CliError, add_placement, floats, guarded
from valter.cli.register import add_probe_index

RUNS = ("neither", "registration", "both")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "e2e",
        help="a mesh part's scan in lockstep: neither, registration only, registration + ALTER",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", type=Path, help="'cylinder' or the part's model, STL/OBJ/PLY in mm")
    p.add_argument("--out", type=Path, default=Path("plan-e2e-out"), help="output folder")
    add_placement(p)
    p.add_argument("--tilt", type=float, default=30.0, help="probe holder's lean, deg (30)")
    p.add_argument("--index", type=float, default=24.0, help="pass spacing, mm (default 24)")
    p.add_argument("--step", type=float, default=5.0, help="via-point spacing, mm (5)")
    p.add_argument("--surface-speed", type=float, default=40.0, help="mm/s (default 40)")
    p.add_argument(
        "--true-offset", type=floats(3, "X,Y,Z"), default=(3.0, -4.0, 0.0), metavar="X,Y,Z",
        help="the real part's shift from the nominal, WORLD mm (default 3,-4,0: 5 mm)",
    )  # fmt: skip
    p.add_argument(
        "--true-tilt", type=floats(2, "AX,AY"), default=(1.8, 2.4), metavar="AX,AY",
        help="its tilt about WORLD X then Y about the mesh's centroid, deg (1.8,2.4: 3 deg)",
    )  # fmt: skip
    p.add_argument("--noise-mm", type=float, default=0.02, help="probe range noise (0.02)")
    p.add_argument("--seed", type=int, default=1, help="probe noise seed (default 1)")
    p.add_argument("--max-std", type=float, default=0.05, help="as for valter register")
    add_probe_index(p)
    p.add_argument("--rings", type=int, default=4, help="cylinder: rings scanned (default 4)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return guarded(lambda: _run(args), "valter plan e2e")


def _run(args: argparse.Namespace) -> int:
    from valter.cli import register
    from valter.planning.evaluate import figures, scan_errors
    from valter.planning.probing import recorded_points
    from valter.planning.registration import move_path

    if not args.noise_mm > 0:
        raise ValueError(f"--noise-mm {args.noise_mm}; allowed: > 0 mm")
    register.check_out(args.out)
    out: Path = args.out
    (out / "register").mkdir(parents=True, exist_ok=True)
    rod = str(args.model) == "cylinder"
    planted = None if rod else _planted_flaws(args.model)  # its form, before planning
    part, plan, region = _rod_scan(args) if rod else _mesh_scan(args)
    flawed = part if planted is None else _plant(part, planted, region, args.model)
    true = flawed.displaced(args.true_offset, args.true_tilt)
    reg = argparse.Namespace(**vars(args), part=str(args.model))
    probe_path, probed_region = register.probing_path(part, reg)
    probed = register.lockstep_run(
        out / "register", "register", probe_path, part, true, args.noise_mm, args.seed, False
    )
    points, _ = recorded_points(probed)
    fit, report, registered = register.fit_part(part, probed_region, points, reg)
    register.write_registration(out / "register", report, probed, registered)
    moved = fit.move(plan) if rod else move_path(plan, fit)
    table: dict = {"fit": report}
    for label, path, nominal, correct in (
        ("neither", plan, part, False),
        ("registration", moved, registered, False),
        ("both", moved, registered, True),
    ):
        recording = register.lockstep_run(
            out, label, path, nominal, true, args.noise_mm, args.seed, correct
        )
        truth = out / f"{label}-truth.npz"
        if rod:
            table[label] = rod_figures(recording, truth, true, path)
        else:
            errors, incidence = scan_errors(
                recording, truth, true, region, path.beam_tool, path.standoff_mm
            )
            table[label] = figures(errors, incidence)
        if table[label]["cycles_scored"] == 0:
            raise CliError(f"the {label} run's beam never met the inspected region", 1)
    if rod:
        table["flaws_planted"] = [f.to_dict() for f in part.flaws]
        table["flaws_found"] = inspect(out / "both.mcap", out / "cscan")["flaws"]
    elif planted:
        from valter.cli.cscan_raster import compare
        from valter.planning.parts import flaws_file

        result = inspect(out / "both.mcap", out / "cscan", flaws_file(args.model))
        table["flaws_planted"] = [f.to_dict() for f in planted]
        table["flaws_found"] = result["flaws"]
        on_true = on_true_part(result["flaws"], registered, true)
        table["cscan"] = compare(table["flaws_planted"], on_true)
        table["cscan_registered_frame"] = result["comparison"]
    try:
        (out / "e2e.json").write_text(json.dumps(table, indent=1) + "\n")
    except OSError as exc:
        raise CliError(f"cannot write {out / 'e2e.json'}: {exc.strerror}", 1) from None
    print(render(args.model.name, table))
    for key in ("flaws_planted", "flaws_found"):
        for flaw in table.get(key, []):
            print(f"{key.replace('_', ' ')}: {json.dumps(flaw)}")
    return EXIT_OK


def _mesh_scan(args: argparse.Namespace):
    """The nominal mesh part, its raster and the inspected faces."""
    from valter.planning.mesh_workpiece import MeshWorkpiece
    from valter.planning.raster import RasterSettings, Selection, raster_path

    part = MeshWorkpiece.load(args.model.resolve(), args.at, args.yaw)
    settings = RasterSettings(
        index_mm=args.index, step_mm=args.step, surface_speed_mm_s=args.surface_speed,
        tilt_deg=args.tilt,
    )  # fmt: skip
    plan = raster_path(part, Selection(args.cone_axis, args.cone), settings, name="SCAN")
    return part, plan.path, plan.selected


def on_true_part(found: list[dict], registered, true) -> list[dict]:
    """The C-scan's flaws (``point_mm`` in the registered part's model frame, the frame
    the C-scan maps into) moved into the TRUE part's model frame through the emulator's
    truth (evaluation only): where on the real part the indication lies, whatever the
    registration left unobserved."""
    import numpy as np

    move = np.linalg.inv(true.world_from_model()) @ registered.world_from_model()
    return [{**f, "point_mm": [round(float(v), 2) for v in
                               move[:3, :3] @ np.asarray(f["point_mm"]) + move[:3, 3]]}
            for f in found]  # fmt: skip


def _plant(part, planted: list, region, model: Path):
    """``part`` with the ``planted`` flaws of ``<model>.flaws.json``, on the raster's
    inspected faces ``region``; ValueError names the file."""
    from valter.planning.parts import flaws_file

    try:
        return part.with_flaws(planted, scanned=region)
    except ValueError as exc:
        raise ValueError(f"{flaws_file(model)}: {exc}") from None


def _planted_flaws(model: Path) -> list | None:
    """The planted flaws of ``<model>.flaws.json``, or None without that file."""
    from valter.flaws import load_flaws_file
    from valter.planning.parts import flaws_file

    file = flaws_file(model)
    return load_flaws_file(file) if file.is_file() else None


def _rod_scan(args: argparse.Namespace):
    """The demo's rod with its planted flaws and its rings (``--rings``, 36 via-points
    each, the demo's spacing: half a pitch from either end)."""
    from valter.cli.demo import PLANTED_FLAWS
    from valter.cli.register import DEMO_ROD
    from valter.paths import Cylinder
    from valter.paths.cylinder_scan import cylinder_scan
    from valter.workpiece import workpiece_from_dict

    if not 1 <= args.rings <= 20:
        raise ValueError(f"--rings {args.rings}; allowed 1..20")
    part = workpiece_from_dict({**DEMO_ROD, "flaws": PLANTED_FLAWS})
    rod = Cylinder(tuple(part.base_mm.tolist()), part.radius_mm, part.height_mm)
    plan = cylinder_scan(
        rod, "rings", index_mm=part.height_mm / args.rings,
        step_mm=2 * math.pi * part.radius_mm / 35.5, surface_speed_mm_s=args.surface_speed,
        end_margin_mm=0.0, name="SCAN",
    )  # fmt: skip
    return part, plan, None


def rod_figures(recording: Path, truth: Path, true, path) -> dict:
    """The demo's figures of a rod run (valter.estimation.evaluate, after the first
    second) and the count of ALTER cycles scored."""
    from valter.estimation.evaluate import evaluate_run
    from valter.recording import read_recording

    cycles = len(read_recording(recording, ["/gateway/correction"]).topic("/gateway/correction"))
    figures = evaluate_run(recording, truth, true, path.beam_tool, path.standoff_mm)
    return {"cycles_scored": cycles, **figures,
            "true_incidence_median_deg": None}  # fmt: skip


def inspect(recording: Path, out: Path, planted: Path | None = None) -> dict:
    """``valter cscan RECORDING --out OUT [--planted FILE]``: its flaws.json."""
    import subprocess
    import sys

    extra = [] if planted is None else ["--planted", str(planted)]
    result = subprocess.run(
        [sys.executable, "-m", "valter.cli", "cscan", str(recording), "--out", str(out), *extra],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if result.returncode != 0:
        raise CliError(f"valter cscan failed: {result.stderr[-2000:]}", 1)
    return json.loads((out / "flaws.json").read_text())


def render(name: str, table: dict) -> str:
    rows = [
        f"{name}: true standoff error / incidence over the inspected region",
        f"{'run':<13} {'cycles':>6}  standoff RMS / max mm   incidence RMS / median deg",
    ]
    for label in RUNS:
        f = table[label]
        rows.append(
            f"{label:<13} {f['cycles_scored']:>6}  {f['true_standoff_rms_mm']:>8.3f} / "
            f"{f['true_standoff_max_mm']:<8.3f}     {f['true_incidence_rms_deg']:>6.3f} / "
            f"{f['true_incidence_median_deg'] or float('nan'):.3f}"
        )
    if "cscan" in table:
        c, r = table["cscan"], table["cscan_registered_frame"]
        rows.append(f"C-scan of 'both': {c['found']} of {c['planted']} planted flaws found, "
                    f"{c['missed']} missed, {c['false']} false (on the real part; at their "
                    f"place in the registered part's frame: {r['found']})")  # fmt: skip
    return "\n".join(rows)
