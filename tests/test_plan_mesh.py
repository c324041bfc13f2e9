"""Mesh scan planning on the shipped test parts: the parts themselves, the raster over the
curved panel with a hole (coverage, the hole avoided, the probe normal at its standoff),
the program run unchanged in the emulator, and clear errors. Written from
docs/planning.md."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from emulator.controller import Controller, ControllerError
from emulator.offset import AlterIncrement
from valter.cli import main
from valter.kinematics import Puma560
from valter.planning.coverage import coverage, scan_track
from valter.planning.mesh_workpiece import MeshWorkpiece
from valter.planning.raster import RasterSettings, Selection, raster_path

HOLE_WORLD = np.array((490.0, 40.0))  # panel hole (40, 10) turned by yaw 90, then at 500,0


@pytest.fixture(scope="module")
def part_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("parts")
    assert main(["plan", "parts", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def panel(part_dir):
    return MeshWorkpiece.load(part_dir / "panel.stl", (500.0, 0.0, 200.0), 90.0)


def test_parts_are_closed_and_made_the_same_every_time(part_dir, tmp_path):
    assert main(["plan", "parts", "--out", str(tmp_path), "--format", "stl"]) == 0
    for name, euler in (("panel", 0), ("elbow", 0), ("blade", 2)):
        mesh = trimesh.load(part_dir / f"{name}.stl", force="mesh")
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
        assert mesh.euler_number == euler  # the panel's hole and the pipe make a torus
        assert (part_dir / f"{name}.stl").read_bytes() == (tmp_path / f"{name}.stl").read_bytes()
    hole = trimesh.load(part_dir / "panel.stl", force="mesh")
    rays = trimesh.ray.ray_triangle.RayMeshIntersector(hole)
    assert not rays.intersects_any([[40.0, 10.0, 100.0]], [[0.0, 0.0, -1.0]])[0]
    assert rays.intersects_any([[40.0, 35.0, 100.0]], [[0.0, 0.0, -1.0]])[0]


def test_mesh_workpiece_answers_ray_queries_like_the_analytic_ones(panel):
    hit = panel.intersect((500.0, 0.0, 400.0), (0.0, 0.0, -1.0))
    assert hit is not None and hit.normal[2] > 0.99
    assert hit.distance_mm == pytest.approx(400.0 - hit.point_mm[2])
    assert panel.intersect((490.0, 40.0, 400.0), (0.0, 0.0, -1.0)) is None  # the hole
    assert panel.intersect((500.0, 0.0, 400.0), (0.0, 0.0, 1.0)) is None
    moved = panel.displaced(offset_mm=(0.0, 0.0, 5.0))
    assert moved.intersect((500.0, 0.0, 400.0), (0, 0, -1)).distance_mm == pytest.approx(
        hit.distance_mm - 5.0
    )
    np.testing.assert_allclose(panel.normal_at(hit.point_mm), hit.normal, atol=1e-9)
    assert panel.to_dict()["type"] == "mesh" and len(panel.to_dict()["sha256"]) == 64


def test_panel_raster_covers_the_region_and_avoids_the_hole(panel):
    settings = RasterSettings(index_mm=8.0, step_mm=5.0, footprint_mm=5.0)
    plan = raster_path(panel, Selection(), settings)
    result = coverage(panel, plan.selected, plan.path, settings.footprint_mm)
    assert result.fraction >= 0.95
    assert plan.runs > plan.info["lines"]  # passes over the hole are cut in two
    track = scan_track(plan.path, 1.0)
    assert np.min(np.linalg.norm(track[:, :2] - HOLE_WORLD, axis=1)) > 19.5
    # every scanned spot lies on the part's surface (not in the air over the hole)
    _, distance, _ = trimesh.proximity.closest_point(panel.mesh, track[::7])
    assert distance.max() < 0.5
    # the probe looks along the surface normal at the standoff, at every scanned via-point
    path = plan.path
    for i in np.flatnonzero(path.scanning)[::25]:
        loc = path.points[i]
        beam = loc.rotation() @ np.asarray(path.beam_tool)
        hit = panel.intersect((loc.x, loc.y, loc.z), beam)
        assert hit is not None and hit.distance_mm == pytest.approx(20.0, abs=0.1)
        assert np.degrees(np.arccos(-beam @ hit.normal)) < 3.0


def test_panel_program_runs_unchanged_in_the_emulator(part_dir, tmp_path, capsys):
    out = tmp_path / "panel.v2"
    argv = ["plan", "mesh", str(part_dir / "panel.stl"), "--yaw", "90", "--index", "20",
            "--step", "10", "--surface-speed", "40", "--alter-mode", "2", "--out", str(out),
            "--coverage-png", str(tmp_path / "cov")]  # fmt: skip
    assert main(argv) == 0
    assert "coverage" in capsys.readouterr().err
    assert (tmp_path / "cov").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # the name given,
    assert not (tmp_path / "cov.png").exists()  # not matplotlib's cov.png beside it
    text = out.read_text()
    assert f"; model: {part_dir / 'panel.stl'}" in text
    assert "; sha256: " in text and "index_mm=20.0" in text
    controller = Controller(Puma560())
    controller.load(text, out.name)
    controller.execute("RASTER")
    results = []
    while controller.running:
        assert len(results) < 100000
        external = AlterIncrement() if results and results[-1].alter_active else None
        results.append(controller.step(external))
    assert not [e for r in results for e in r.events if isinstance(e, ControllerError)]
    assert sum(r.alter_active for r in results) > 200
    assert text.count("ALTON 2") > 10  # ALTER off over every gap


@pytest.mark.parametrize(
    ("extra", "code", "fragment"),
    [
        (["--cone-axis", "0,1,1", "--cone", "5"], 1, "no face of the model has its normal"),
        (["--cone-axis", "1,0,0", "--cone", "5"], 1, "but no pass of 8 mm index"),
        (["--box", "0,0,0,1,1,1"], 1, "no face of the model"),
        (["--index", "0"], 2, "index_mm = 0"),
        (["--cone", "0"], 2, "cone_deg = 0"),
    ],
)
def test_bad_selections_and_values(part_dir, capsys, extra, code, fragment):
    assert main(["plan", "mesh", str(part_dir / "panel.stl"), *extra]) == code
    assert fragment in capsys.readouterr().err


def test_bad_model_files(tmp_path, capsys):
    (tmp_path / "junk.stl").write_bytes(b"solid junk\nnot a facet\n")
    (tmp_path / "part.step").write_text("ISO-10303-21;")
    for name, fragment in (("junk.stl", "junk.stl"), ("part.step", "unsupported model format"),
                           ("missing.obj", "no such model file")):  # fmt: skip
        assert main(["plan", "mesh", str(tmp_path / name)]) == 1
        assert fragment in capsys.readouterr().err


def test_an_unreachable_mesh_path_is_refused(part_dir, tmp_path, capsys):
    out = tmp_path / "far.json"
    argv = ["plan", "mesh", str(part_dir / "blade.stl"), "--at", "1200,0,0", "-o", str(out)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "unreachable, nothing written" in err and "via-point 0" in err
    assert not out.exists()
    argv = ["plan", "mesh", str(part_dir / "blade.stl"), "--yaw", "90", "--at", "600,-100,180",
            "--cone", "60", "-o", str(out)]  # fmt: skip
    assert main(argv) == 0
    data = json.loads(out.read_text())
    assert data["workpiece"]["pose"]["at_mm"] == [600.0, -100.0, 180.0] and data["config"]
    assert main(["plan", "check", str(out)]) == 0
    data["points"][3][0] += 900.0
    out.write_text(json.dumps(data))
    assert main(["plan", "check", str(out)]) == 1
    assert "unreachable" in capsys.readouterr().out


def test_the_probe_builds_a_mesh_parts_ray_index_before_its_first_sample(
    panel, monkeypatch
) -> None:
    """A lockstep request waits for its cycle's sample: the Embree scene trimesh would
    build at the first ray cast is built when the probe starts, so the first sample casts
    with it."""
    from valter.sensors.ultrasound import UltrasoundProbe

    args = UltrasoundProbe.build_parser().parse_args(["--workpiece", json.dumps(panel.to_dict())])
    probe = UltrasoundProbe(args)
    part = probe.simulator.workpiece

    def no_second_build(*_args, **_kwargs):
        raise AssertionError("the ray index was built at the first cast")

    monkeypatch.setattr(trimesh.ray.ray_pyembree, "TriangleMesh", no_second_build)
    hit = part.intersect(part.mesh.centroid + np.array([0.0, 0.0, 100.0]), [0.0, 0.0, -1.0])
    assert hit is not None
