"""Cylinder scan planning: rings against the spiral, `valter plan check`, the exported
program run unchanged in the emulator (lockstep), and the formats. Written from
docs/planning.md and docs/val2-subset.md."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

from emulator.controller import Controller, ControllerError, CycleResult
from emulator.offset import AlterIncrement
from valter.cli import main
from valter.kinematics import Puma560
from valter.paths import Cylinder
from valter.paths.cylinder_scan import cylinder_scan
from valter.planning.check import check_path
from valter.planning.export import path_from_dict, path_to_dict, program_text
from valter.planning.oat import find_unwinds

ROD = Cylinder(base=(500.0, 150.0, 200.0), radius=40.0, height=120.0)


def run_program(text: str, name: str, filename: str = "scan.v2") -> list[CycleResult]:
    controller = Controller(Puma560())
    controller.load(text, filename)
    controller.execute(name)
    results: list[CycleResult] = []
    while controller.running:
        assert len(results) < 60000
        external = AlterIncrement() if results and results[-1].alter_active else None
        results.append(controller.step(external))
    return results


def test_rings_never_pass_180_while_the_spiral_does():
    rings = cylinder_scan(ROD, "rings", index_mm=20.0, step_mm=15.0)
    spiral = cylinder_scan(ROD, "spiral", index_mm=20.0, step_mm=15.0)
    assert all(abs(v) <= 180.0 for p in rings.points for v in (p.o, p.a, p.t))
    assert find_unwinds(rings.points) == []
    assert max(p.t for p in spiral.points) > 180.0
    unwinds = find_unwinds(spiral.points)
    assert unwinds and all(u.angle == "T" and abs(u.actual_deg) > 300 for u in unwinds)
    assert check_path(rings).ok
    report = check_path(spiral)
    assert not report.ok and "rings" in report.advice
    assert any("O/A/T" in p for p in report.problems)


def test_plan_check_cli_accepts_rings_and_refuses_the_spiral(tmp_path, capsys):
    for scheme, code in (("rings", 0), ("spiral", 1)):
        out = tmp_path / f"{scheme}.json"
        argv = ["plan", "cylinder", "--scheme", scheme, "--height", "120", "--index", "20",
                "--out", str(out)]  # fmt: skip
        assert main(argv) == 0
        capsys.readouterr()
        assert main(["plan", "check", str(out)]) == code
        table = capsys.readouterr().out
        assert "joint-limit margin" in table and "wrist singularity" in table
        assert "joint speed" in table and "O/A/T past +-180" in table
        if code:
            assert "CANNOT run" in table and "passes +-180" in table
        assert main(["plan", "check", str(out), "--json"]) == code
        assert json.loads(capsys.readouterr().out)["ok"] is (code == 0)


def test_exported_rings_run_unchanged_in_the_emulator(tmp_path):
    out = tmp_path / "scan.v2"
    argv = ["plan", "cylinder", "--height", "60", "--index", "20", "--step", "20",
            "--surface-speed", "15", "--alter-mode", "2", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    text = out.read_text()
    header = [line for line in text.splitlines() if line.startswith(";")]
    assert any(line.startswith("; model: parametric") for line in header)
    assert any(line.startswith("; sha256: ") and len(line.split()[-1]) == 64 for line in header)
    assert any("index_mm=20.0" in line and "standoff_mm=20.0" in line for line in header)
    results = run_program(text, "RINGS", out.name)
    errors = [e for r in results for e in r.events if isinstance(e, ControllerError)]
    assert errors == []
    assert sum(r.alter_active for r in results) > 100
    # the beam's spot on the rod moves at the asked surface speed while the probe scans
    beam = np.array([r.tool.rotation() @ (-1.0, 0.0, 0.0) for r in results])
    spots = np.array([(r.tool.x, r.tool.y, r.tool.z) for r in results]) + 20.0 * beam
    radial = np.hypot(spots[:, 0] - 500.0, spots[:, 1] - 150.0)
    scanning = np.array([r.alter_active for r in results])
    # MOVES cuts the chord between via-points: the spot dips by at most the sagitta (+ blend)
    per_turn = math.ceil(2 * math.pi * 40.0 / 20.0)
    sagitta = 60.0 * (1.0 - math.cos(math.pi / per_turn))
    assert radial[scanning].max() < 40.0 + 1e-3
    assert radial[scanning].min() > 40.0 - sagitta - 0.2
    speeds = np.linalg.norm(np.diff(spots, axis=0), axis=1) / 0.028
    moving = scanning[1:] & (speeds > 1.0)
    assert np.median(speeds[moving]) == pytest.approx(15.0, rel=0.1)


def test_csv_and_json_formats(tmp_path, capsys):
    assert main(["plan", "cylinder", "--height", "40", "--index", "20", "--format", "csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    path = cylinder_scan(Cylinder(height=40.0), index_mm=20.0)
    assert len(rows) == len(path.points)
    surface = np.array([[float(r[f"surface_{k}_mm"]) for k in "xyz"] for r in rows])
    assert np.allclose(np.hypot(surface[:, 0] - 500.0, surface[:, 1] - 150.0), 40.0)
    back = path_from_dict(json.loads(json.dumps(path_to_dict(path))))
    assert program_text(back) == program_text(path)


@pytest.mark.parametrize(
    ("argv", "code", "fragment"),
    [
        (["--index", "0"], 2, "index_mm = 0"),
        (["--radius", "-1"], 2, "cylinder radius = -1"),
        (["--surface-speed", "5000"], 2, "needs SPEED"),
        (["--base", "1500,0,200"], 1, "unreachable"),
        (["--alter-mode", "9"], 2, "alter_mode = 9"),
    ],
)
def test_bad_values(capsys, argv, code, fragment):
    assert main(["plan", "cylinder", *argv]) == code
    assert fragment in capsys.readouterr().err


def test_check_reports_an_unreachable_path_and_a_bad_file(tmp_path, capsys):
    path = cylinder_scan(ROD, index_mm=40.0)
    data = path_to_dict(path)
    data["points"][5] = [1500.0, 0.0, 300.0, 0.0, 90.0, 0.0]
    bad = tmp_path / "far.json"
    bad.write_text(json.dumps(data))
    assert main(["plan", "check", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "unreachable" in out and "via-point 5" in out
    (tmp_path / "junk.json").write_text("{not json")
    assert main(["plan", "check", str(tmp_path / "junk.json")]) == 1
    assert "not a planned path" in capsys.readouterr().err
    (tmp_path / "deep.json").write_text("[" * 50_000)  # was a RecursionError traceback
    assert main(["plan", "check", str(tmp_path / "deep.json")]) == 1
    assert "not a planned path" in capsys.readouterr().err
    assert main(["plan", "check", str(tmp_path / "missing.json")]) == 1
    assert math.isfinite(path.speed_percent)


def test_mcap_channel_of_the_planned_path(tmp_path, capsys):
    from mcap.reader import make_reader

    out = tmp_path / "rings.mcap"
    assert main(["plan", "cylinder", "--height", "40", "--index", "20", "-o", str(out)]) == 0
    with out.open("rb") as stream:
        reader = make_reader(stream)
        messages = list(reader.iter_messages())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert len(messages) == 1
    schema, channel, message = messages[0]
    assert channel.topic == "/plan/path" and schema.name == "foxglove.PosesInFrame"
    data = json.loads(message.data)
    path = cylinder_scan(Cylinder(height=40.0), index_mm=20.0)
    assert data["frame_id"] == "world" and len(data["poses"]) == len(path.points)
    first = data["poses"][0]["position"]
    assert (first["x"], first["y"], first["z"]) == pytest.approx(
        (path.points[0].x * 1e-3, path.points[0].y * 1e-3, path.points[0].z * 1e-3)
    )
    assert len(metadata["valter.plan"]["sha256"]) == 64
    assert main(["plan", "cylinder", "--format", "mcap"]) == 2
    assert "needs --out" in capsys.readouterr().err


def test_oat_analysis_of_hand_written_moves():
    from valter.kinematics import Location

    moves = [
        Location(500, 0, 300, 0, 90, 170),
        Location(500, 0, 300, 0, 90, 190),  # T passes 180: stored -170, turns -340
        Location(500, 0, 300, -175, 90, 190),  # O from 0 to -175: no crossing
        Location(500, 0, 300, -185, 90, 190),  # O passes -180: stored 175
    ]
    found = find_unwinds(moves)
    assert [(u.index, u.angle) for u in found] == [(1, "T"), (3, "O")]
    assert found[0].intended_deg == pytest.approx(20.0)
    assert found[0].actual_deg == pytest.approx(-340.0)
    assert found[1].actual_deg == pytest.approx(350.0)
    assert "passes +-180" in found[0].describe()
