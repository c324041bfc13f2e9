"""``valter cscan RECORDING``: the inspection result of a scan, the C-scan.

From a gateway recording (``valter-gateway --record``) of a single-element probe that sent
its A-scans (``valter-sensor-ultrasound --ascan``) it maps, over the unrolled scanned
surface of the cylinder (height along the axis x angle about it, in the part's frame of
:meth:`valter.workpiece.Cylinder.surface_coords`), the gated echo between the front surface
and the back wall: its peak amplitude (relative to the normal-incidence front echo) and its
depth below the surface, ``(t_peak - t_front) c / 2`` with c the part's sound speed.

Each sample is placed where its beam met the surface: the tool pose from the recorded joint
feedback and the TOOL transform of the LOCATION_REPORT, plus the standoff along the beam.
The part's frame is that of the cylinder fitted to all those surface points
(:func:`valter.estimation.fit_cylinder`), so the map is in the real part's coordinates, not
the nominal model's. The gate opens ``--gate-front`` us after the front echo and closes
``--gate-back`` us before the back wall the fitted geometry predicts.

A flaw is a connected set of cells whose gated amplitude is above ``--threshold``: its
position (centre, mm and deg), size (extent along the ring, mm; along the axis, mm, 0 when
one ring saw it) and depth (mm, the median of its cells).

A mesh part's recording (a raster, ``valter plan mesh``; the recorded nominal part, as
``valter register`` placed it, is the part's frame) maps over the raster's own coordinates
instead: pass line index x distance along the line (mm), each flaw also mapped back to a
point of the part in its model file's frame (:mod:`valter.cli.cscan_raster`). Its gate
defaults suit a thin wall (0.3 and 0.3 us; the rod's 0.6 and 1.0). With ``--planted
FILE`` (a ``<part>.flaws.json`` of ``valter plan parts``; evaluation only) the flaws found
are compared with those planted: found, missed, false.

Writes into ``--out`` (default: next to the recording): ``cscan_amplitude.png`` and
``cscan_depth.png`` (with colour bars), ``cscan.npz`` (``height_mm`` rows, ``angle_deg``
columns, or for a raster ``line_w_mm`` rows and ``along_mm`` columns; ``amplitude``,
``depth_mm``, ``backwall``: NaN where nothing was measured) and ``flaws.json``; prints
the flaws found as JSON.

Exit codes: 0 the C-scan was written, 1 the recording has no A-scans or cannot be read,
2 bad usage.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

ANGLE_STEP_DEG = 1.0
#: the longest gate offset accepted (us): 10 us is a 30 mm steel wall's round trip
GATE_MAX_US = 10.0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "cscan",
        help="C-scan (gated amplitude and depth over the unrolled surface) and flaws found",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("recording", type=Path, help="MCAP recording of valter-gateway --record")
    p.add_argument("--out", type=Path, help="output folder (default: the recording's folder)")
    p.add_argument(
        "--workpiece",
        metavar="JSON|@FILE",
        help="nominal part (default: the gateway's workpiece in the recording)",
    )
    p.add_argument(
        "--threshold", type=float, default=0.08, help="gated amplitude of a flaw (default 0.08)"
    )
    p.add_argument(
        "--gate-front", type=float, metavar="US",
        help="gate start after the front echo, us (default 0.6 rod, 0.3 mesh)",
    )  # fmt: skip
    p.add_argument(
        "--gate-back", type=float, metavar="US",
        help="gate end before the back wall, us (default 1.0 rod, 0.3 mesh)",
    )  # fmt: skip
    p.add_argument(
        "--planted", type=Path, metavar="FILE",
        help="mesh part: compare with these planted flaws (evaluation only)",
    )  # fmt: skip
    p.set_defaults(func=run)


def surface_samples(recording: Path, nominal_text: str | None):
    """The scan's samples that carry an A-scan: their surface points (N x 3, WORLD mm),
    beams (N x 3), A-scans and front-echo times (us), and the nominal part."""
    import pinocchio as pin

    from valter.kinematics import load_puma560_model, tool_from_pose
    from valter.recording import read_recording
    from valter.sensors.ultrasound import load_workpiece

    topics = ["/config", "/alter/location", "/gateway/correction", "/sensor"]
    rec = read_recording(recording, topics)
    configs, locations = rec.topic("/config"), rec.topic("/alter/location")
    if not configs or not locations:
        raise ValueError(f"{recording}: not a valter-gateway recording of an ALTER session")
    config = configs[0].data
    nominal = load_workpiece(nominal_text or config.get("workpiece") or None)
    beam_tool = np.asarray(config["beam_tool"], dtype=float)
    report = locations[0].data
    tool = tool_from_pose([report[k] for k in "xyzoat"], report["joints"])
    model, frame = load_puma560_model(tool=tool, wrist_limits=False)
    data = model.createData()
    sensor = {}
    for m in rec.topic("/sensor"):
        payload = m.data.get("payload")
        accepted = m.data.get("verdict") == "accepted" and isinstance(payload, dict)
        if accepted and payload.get("ascan") is not None:
            sensor[(m.data["key"], payload["seq"])] = payload
    points, beams, scans, fronts = [], [], [], []
    for m in rec.topic("/gateway/correction"):
        s = sensor.get((m.data["sample_key"], m.data["sample_seq"]))
        if s is None:
            continue
        pin.framesForwardKinematics(model, data, np.radians(m.data["joints_deg"]))
        placement = data.oMf[frame]
        beam = placement.rotation @ beam_tool
        points.append(1000.0 * placement.translation + s["standoff_mm"] * beam)
        beams.append(beam)
        scans.append(s["ascan"])
        fronts.append(s["tof_us"])
    return np.array(points), np.array(beams), scans, np.array(fronts), nominal


def gated(scans, fronts, backs, gate_front: float, gate_back: float):
    """Per A-scan: peak of |v| in [front + gate_front, back - gate_back] (us), its delay
    after the front echo (us), and the back-wall echo's peak near ``backs``."""
    from valter.sensors.ascan import decode_ascan

    peak, delay, wall = (np.full(len(scans), math.nan) for _ in range(3))
    for i, (scan, front, back) in enumerate(zip(scans, fronts, backs, strict=True)):
        t, v = decode_ascan(scan)
        env = np.abs(v)
        inside = (t >= front + gate_front) & (t <= back - gate_back)
        if inside.any():
            k = int(np.argmax(np.where(inside, env, -1.0)))
            peak[i], delay[i] = env[k], t[k] - front
        near = np.abs(t - back) <= gate_back
        wall[i] = env[near].max() if near.any() else 0.0
    return peak, delay, wall


def cscan(args: argparse.Namespace) -> dict[str, Any]:
    """Build the maps and find the flaws; returns what is written."""
    from valter.workpiece import Cylinder

    points, beams, scans, fronts, nominal = surface_samples(args.recording, args.workpiece)
    if len(points) < 10:
        raise ValueError(f"{args.recording}: {len(points)} samples with an A-scan; need >= 10")
    rod = isinstance(nominal, Cylinder)
    if args.gate_front is None:
        args.gate_front = 0.6 if rod else 0.3
    if args.gate_back is None:
        args.gate_back = 1.0 if rod else 0.3
    if rod:
        if args.planted is not None:
            raise ValueError("--planted is for a mesh part's raster; this recording is the rod's")
        return _rod(args, points, beams, scans, fronts, nominal)
    return _raster(args, points, beams, scans, fronts, nominal)


def _raster(args, points, beams, scans, fronts, nominal) -> dict[str, Any]:
    """A mesh part's C-scan over its raster (:mod:`valter.cli.cscan_raster`)."""
    from valter.cli import cscan_raster as cr

    c_mm_us = nominal.sound_speed_m_s / 1000.0
    backs = fronts + 2.0 * cr.back_wall_paths(nominal, points, beams) / c_mm_us
    peak, delay, wall = gated(scans, fronts, backs, args.gate_front, args.gate_back)
    model_points, model_beams = cr.model_frame(nominal, points, beams)
    grid = cr.raster_map(model_points, model_beams, peak, delay, wall, c_mm_us)
    flaws = cr.find_flaws(grid, args.threshold)
    out = args.out or args.recording.parent
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "cscan.npz", line_w_mm=grid["line_w_mm"],
                        along_mm=grid["along_mm"], amplitude=grid["amplitude"],
                        depth_mm=grid["depth_mm"], backwall=grid["backwall"])  # fmt: skip
    v, u, w = grid["axes"]
    result: dict[str, Any] = {
        "samples": len(points),
        "lines": len(grid["line_w_mm"]),
        "axes_model_frame": {
            "view": v.round(4).tolist(),
            "pass": u.round(4).tolist(),
            "index": w.round(4).tolist(),
        },
        "flaws": flaws,
    }
    if args.planted is not None:
        result["comparison"] = cr.compare(args.planted_flaws, flaws)
    (out / "flaws.json").write_text(json.dumps(result, indent=2) + "\n")
    edges = np.append(grid["along_mm"], grid["along_mm"][-1] + cr.ALONG_STEP_MM)
    marks = [(f["along_mm"], float(np.mean(f["lines"]))) for f in flaws]
    rows = np.arange(len(grid["line_w_mm"]), dtype=float)
    labels = ("distance along the pass line (mm)", "pass line index")
    _plot(out, edges, rows, grid["amplitude"], grid["depth_mm"], marks, labels)
    return result


def _planted(file: Path) -> list[dict[str, Any]]:
    """The planted flaws of a ``<part>.flaws.json`` (checked as a workpiece's are)."""
    from valter.flaws import load_flaws_file

    try:
        return [f.to_dict() for f in load_flaws_file(file)]
    except ValueError as exc:
        raise ValueError(f"--planted {exc}") from None


def _rod(args, points, beams, scans, fronts, nominal) -> dict[str, Any]:
    """The rod's C-scan over its unrolled surface."""
    from valter.cli.cscan_raster import cell_values, flaw_regions, strongest_per_cell
    from valter.estimation import CylinderModel, fit_cylinder

    fit = fit_cylinder(CylinderModel(nominal), points, 0.2)
    part = fit.cylinder
    c_mm_us = part.sound_speed_m_s / 1000.0
    backs = np.array([fronts[i] + 2 * part.exit_distance(points[i], beams[i]) / c_mm_us
                      for i in range(len(points))])  # fmt: skip
    peak, delay, wall = gated(scans, fronts, backs, args.gate_front, args.gate_back)
    height, angle = part.surface_coords(points)
    rings = _rings(height)
    columns = np.arange(-180.0, 180.0, ANGLE_STEP_DEG)
    row = np.abs(height[:, None] - rings[None, :]).argmin(axis=1)
    col = np.clip(((angle + 180.0) // ANGLE_STEP_DEG).astype(int), 0, len(columns) - 1)
    best = strongest_per_cell(row, col, peak, (len(rings), len(columns)))
    amp, back = cell_values(peak, best), cell_values(wall, best)
    depth = cell_values(delay, best) * c_mm_us / 2.0
    flaws = [
        _flaw(cells, rings, columns, amp, depth, part.radius_mm)
        for cells in flaw_regions(amp, args.threshold)
    ]
    out = args.out or args.recording.parent
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "cscan.npz", height_mm=rings, angle_deg=columns, amplitude=amp,
                        depth_mm=depth, backwall=back)  # fmt: skip
    result = {
        "samples": len(points),
        "rings": len(rings),
        "fit": fit.to_dict()["parameters"],
        "flaws": flaws,
    }
    (out / "flaws.json").write_text(json.dumps(result, indent=2) + "\n")
    edges = np.append(columns, columns[-1] + ANGLE_STEP_DEG)
    marks = [(f["angle_deg"], f["height_mm"]) for f in flaws]
    labels = ("angle about the axis (deg)", "height along the axis (mm)")
    _plot(out, edges, rings, amp, depth, marks, labels)
    return result


def _flaw(cells, rings, columns, amp, depth, radius_mm: float) -> dict[str, Any]:
    """A flaw's figures from its cells (rows, columns): the centre weighted by amplitude,
    the depth (median), and the extent of the cells at or above half its peak (-6 dB),
    along the ring measured at the reflector's radius (the beams converge on the axis)."""
    rr, cc = cells
    weights = amp[rr, cc]
    angles = np.radians(columns[cc] + 0.5 * ANGLE_STEP_DEG)
    centre = math.atan2(np.average(np.sin(angles), weights=weights),
                        np.average(np.cos(angles), weights=weights))  # fmt: skip
    d = float(np.median(depth[rr, cc]))
    strong = weights >= 0.5 * weights.max()
    spread = np.angle(np.exp(1j * (angles[strong] - centre)))
    extent = float(np.ptp(spread)) + math.radians(ANGLE_STEP_DEG)
    return {
        "height_mm": round(float(np.average(rings[rr], weights=weights)), 2),
        "angle_deg": round(math.degrees(centre), 2),
        "size_along_ring_mm": round(extent * (radius_mm - d), 2),
        "size_along_axis_mm": round(float(np.ptp(rings[rr])), 2),
        "depth_mm": round(d, 2),
        "peak_amplitude": round(float(weights.max()), 3),
        "cells": len(rr),
    }


def _rings(height: np.ndarray, gap_mm: float = 1.0) -> np.ndarray:
    """The distinct heights the scan ran at: clusters of ``height`` over ``gap_mm`` apart."""
    levels = np.sort(height)
    breaks = np.nonzero(np.diff(levels) > gap_mm)[0]
    groups = np.split(levels, breaks + 1)
    return np.array([g.mean() for g in groups if len(g) >= 10])


def _plot(out: Path, edges, rows, amp, depth, marks, labels: tuple[str, str]) -> None:
    """The amplitude and depth maps: ``edges`` the columns' bounds, ``rows`` the rows'
    centres, ``marks`` the flaws found (x, y), ``labels`` the axes'."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for name, data, label, cmap in (
        ("cscan_amplitude.png", amp, "gated peak amplitude (front echo = 1)", "viridis"),
        ("cscan_depth.png", np.where(amp > 0, depth, np.nan), "depth of the gated peak (mm)",
         "plasma"),
    ):  # fmt: skip
        fig, ax = plt.subplots(figsize=(10, 2 + 0.4 * len(rows)))
        half = np.diff(rows).min() / 2 if len(rows) > 1 else 5.0
        y = np.concatenate([rows - half, [rows[-1] + half]]) if len(rows) else [0, 1]
        mesh = ax.pcolormesh(edges, y, np.ma.masked_invalid(data), cmap=cmap, shading="flat")
        fig.colorbar(mesh, ax=ax, label=label)
        for x, y_mark in marks:
            ax.plot(x, y_mark, "r+", markersize=12)
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_title(f"C-scan: {label}; + flaws found")
        fig.tight_layout()
        fig.savefig(out / name, dpi=120)
        plt.close(fig)


def usage_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the arguments themselves (exit 2, before any work), or None: an
    empty or inverted gate, or a threshold no echo can pass, would give a clean "no flaws"
    inspection result."""
    if not (math.isfinite(args.threshold) and 0.0 < args.threshold <= 1.0):
        return f"--threshold {args.threshold}; allowed: 0 < threshold <= 1 (of the front echo)"
    for flag, value in (("--gate-front", args.gate_front), ("--gate-back", args.gate_back)):
        if value is not None and not (math.isfinite(value) and 0.0 <= value <= GATE_MAX_US):
            return f"{flag} {value}; allowed: 0 <= {flag[2:]} <= {GATE_MAX_US:g} us"
    if not args.recording.exists():
        return f"{args.recording}: no such file"
    if args.planted is not None:
        try:
            args.planted_flaws = _planted(args.planted)
        except ValueError as exc:
            return str(exc)
    return None


def run(args: argparse.Namespace) -> int:
    problem = usage_problem(args)
    if problem is not None:
        print(f"valter cscan: {problem}", file=sys.stderr)
        return 2
    try:
        result = cscan(args)
    except ValueError as exc:
        print(f"valter cscan: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(result["flaws"]))
    return 0
