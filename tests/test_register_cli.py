"""``valter register`` end to end, written from docs/planning.md ("Registration through
the emulator"): the probing program runs in valter-emulator (lockstep) with the simulated
probe measuring the real part and valter-gateway recording, and the fit of the recorded
points recovers the part's misplacement; the directions the probing cannot see are named."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from valter.kinematics import Location
from valter.workpiece import workpiece_from_dict


def valter(*args: str, timeout: float = 400) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "valter.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


@pytest.fixture(scope="module")
def rod(tmp_path_factory):
    """The demo's rod really 5 mm off along X and tilted 3 degrees about WORLD Y."""
    out = tmp_path_factory.mktemp("register") / "rod"
    result = valter(
        "register", "cylinder", "--true-offset", "5,0,0", "--true-tilt", "0,3", "--out", str(out)
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return out, json.loads(result.stdout)


def test_the_rods_misplacement_is_recovered_and_its_roll_named(rod) -> None:
    out, report = rod
    assert report == json.loads((out / "registration.json").read_text())
    assert abs(report["shift_mm"]["e1"] - 5.0) < 0.1 and abs(report["shift_mm"]["e2"]) < 0.1
    assert abs(report["axis_tilt_deg"]["e1"] - 3.0) < 0.05
    assert abs(report["axis_tilt_deg"]["e2"]) < 0.05
    assert abs(report["radius_change_mm"]) < 0.1
    assert any("roll" in d for d in report["unobservable"])
    assert report["residual_rms_mm"] < 0.1 and report["points_used"] > 100
    # the registered rod, for the gateway and the scan: where the probe found it
    registered = workpiece_from_dict(json.loads((out / "workpiece.json").read_text()))
    true_axis = np.array([np.sin(np.radians(3.0)), 0.0, np.cos(np.radians(3.0))])
    assert np.degrees(np.arccos(min(1.0, registered.axis @ true_axis))) < 0.05
    top = registered.base_mm + 150.0 * registered.axis  # the axis 150 mm up, across it
    expected = np.array([505.0, 150.0, 200.0]) + 150.0 / true_axis[2] * true_axis
    across = (top - expected) - ((top - expected) @ true_axis) * true_axis
    assert np.linalg.norm(across) < 0.1
    assert (out / "register.v2").read_text().count("ALTON") == 1
    assert (out / "register.mcap").stat().st_size > 0


def test_a_recording_is_fitted_without_running_anything(rod, tmp_path) -> None:
    out, report = rod
    again = valter(
        "register", "cylinder", "--recording", str(out / "register.mcap"),
        "--out", str(tmp_path / "again"),
    )  # fmt: skip
    assert again.returncode == 0, again.stderr[-3000:]
    refit = json.loads(again.stdout)
    assert refit["shift_mm"] == report["shift_mm"]
    assert not list((tmp_path / "again").glob("*.log"))  # no process ran


def test_a_planned_path_is_moved_onto_the_registered_rod(rod, tmp_path) -> None:
    out, _ = rod
    plan = tmp_path / "rings.json"
    planned = valter("plan", "cylinder", "--index", "40", "-o", str(plan))
    assert planned.returncode == 0, planned.stderr
    moved_out = tmp_path / "moved"
    result = valter(
        "register", "cylinder", "--recording", str(out / "register.mcap"), "--path", str(plan),
        "--out", str(moved_out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    moved = json.loads((moved_out / "moved.json").read_text())
    assert len(moved["points"]) == len(json.loads(plan.read_text())["points"])
    # the rings still sweep T within [-180, 180] (no unwind), and every scanning via-point
    # now stands the standoff off the rod where the probe found it, its beam normal to it
    assert all(-180.0 - 1e-6 <= p[5] <= 180.0 + 1e-6 for p in moved["points"])
    rod_found = workpiece_from_dict(json.loads((out / "workpiece.json").read_text()))
    beam_tool = np.asarray(moved["beam_tool"], dtype=float)
    for point, scanning in zip(moved["points"], moved["scanning"], strict=True):
        if not scanning:
            continue
        rotation = Location(*point).rotation()
        hit = rod_found.intersect(point[:3], rotation @ beam_tool)
        assert hit is not None and abs(hit.distance_mm - moved["standoff_mm"]) < 0.01
        assert -(rotation @ beam_tool) @ hit.normal > np.cos(np.radians(0.05))
    assert "ALTON 3" in (moved_out / "moved.v2").read_text()
    checked = valter("plan", "check", str(moved_out / "moved.json"), timeout=300)
    assert checked.returncode == 0, checked.stdout + checked.stderr  # no unwind, in limits


@pytest.mark.parametrize(
    "args, code, words",
    [
        (["cylinder", "--noise-mm", "0"], 2, "--noise-mm"),
        (["cylinder", "--true-offset", "5,0"], 2, "X,Y,Z"),
        (["no-such-part.stl"], 1, "no such model file"),
        (["cylinder", "--recording", "/nonexistent/run.mcap"], 1, "run.mcap"),
    ],
)
def test_bad_input_is_refused_with_a_clear_message(tmp_path, args, code, words) -> None:
    result = valter("register", *args, "--out", str(tmp_path / "out"), timeout=60)
    assert result.returncode == code, result.stderr
    assert words in result.stderr


def test_a_mesh_part_is_registered_through_the_emulator(panel_e2e) -> None:
    """The shipped panel (a hole, bent about one axis) 5 mm and 3 degrees off: the
    registered part's surface lies on the real one to 0.1 mm; the slide along and about
    the bend, which the probing cannot see, is named. The registration is the one
    ``valter plan e2e`` runs first (tests/conftest.py), ``valter register``'s with the same
    part, placement, true offset (3,-4,0 mm) and tilt (1.8,2.4 deg): it writes the same
    files, and one probing run serves both tests."""
    import trimesh

    from valter.planning.mesh_workpiece import MeshWorkpiece
    from valter.sensors.ultrasound import load_workpiece
    from valter.workpiece import tilt_rotation

    root, result = panel_e2e
    assert result.returncode == 0, result.stderr[-3000:]
    model, out = root / "parts" / "panel.stl", root / "e2e" / "register"
    report = json.loads((out / "registration.json").read_text())
    assert len(report["unobservable"]) == 2 and report["residual_rms_mm"] < 0.1
    nominal = MeshWorkpiece.load(model, (500.0, 0.0, 200.0), 90.0)
    true_r = tilt_rotation((1.8, 2.4))
    c = nominal.mesh.centroid
    true = nominal.transformed(true_r, c - true_r @ c + np.array([3.0, -4.0, 0.0]))
    registered = load_workpiece("@" + str(out / "workpiece.json"))
    assert isinstance(registered, MeshWorkpiece)
    top = true.mesh.face_normals[:, 2] > 0.9  # the scanned face, 3 degrees tilted
    centres = true.mesh.triangles_center[top][::200]
    _, gap, _ = trimesh.proximity.closest_point(registered.mesh, centres)
    assert np.median(gap) < 0.05 and np.percentile(gap, 90) < 0.1
    # the nominal part is 5 mm and 3 degrees (up to 12 mm) off the real one
    _, before, _ = trimesh.proximity.closest_point(nominal.mesh, centres)
    assert np.median(before) > 1.0
