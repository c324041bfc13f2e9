"""``valter kin fk`` / ``valter kin ik``: output, JSON and exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from valter.cli import main
from valter.kinematics import ArmConfig, Location, Puma560

VALTER = Path(sys.executable).with_name("valter")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        code = main(["kin", *argv])
    except SystemExit as stop:  # argparse usage errors
        code = int(stop.code)
    out, err = capsys.readouterr()
    return code, out, err


def test_fk_prints_xyzoat_with_negative_joints(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "fk", "0", "-45", "0", "0", "30", "0")
    assert (code, err) == (0, "")
    expected = Puma560().fk([0, -45, 0, 0, 30, 0])
    assert [float(v) for v in out.split()] == pytest.approx(expected.as_tuple(), abs=5e-4)
    assert out.strip() == expected.format()


def test_fk_json_and_tool(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys, "fk", "10", "40", "-160", "20", "60", "30", "--json", "--tool", "0,60,120,0,-90,0"
    )
    assert code == 0
    payload = json.loads(out)
    expected = Puma560(tool=Location(0, 60, 120, 0, -90, 0)).fk([10, 40, -160, 20, 60, 30])
    assert [payload["location"][k] for k in "xyzoat"] == pytest.approx(expected.as_tuple())
    assert payload["config"] == "RIGHTY,ABOVE,NOFLIP"
    assert set(payload["singularity_distances"]) == {"shoulder", "elbow", "wrist"}


def test_fk_joint_limit_and_no_wrist_limits(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "fk", "0", "0", "0", "0", "120", "0")
    assert (code, out) == (1, "")
    assert err == "valter kin fk: *Joint 5 at limit*: 120.0 deg outside [-100, 100]\n"
    code, out, _ = run(capsys, "fk", "0", "0", "0", "0", "120", "0", "--no-wrist-limits")
    assert code == 0 and len(out.split()) == 6


def test_ik_round_trips_the_fk_output(capsys: pytest.CaptureFixture[str]) -> None:
    q = [10.0, 40.0, -160.0, 20.0, 60.0, 30.0]
    loc = Puma560().fk(q)
    code, out, _ = run(capsys, "ik", *(repr(v) for v in loc.as_tuple()))
    assert code == 0
    config, *joints = out.split()
    assert config == "RIGHTY,ABOVE,NOFLIP"
    assert [float(v) for v in joints] == pytest.approx(q, abs=5e-4)


def test_ik_config_all_and_json(capsys: pytest.CaptureFixture[str]) -> None:
    arm = Puma560(wrist_limits=False)
    loc = arm.fk([-90.0, 40.0, -170.0, 20.0, 50.0, 30.0])
    values = [repr(v) for v in loc.as_tuple()]
    code, out, _ = run(capsys, "ik", *values, "--config", "lefty,flip", "--no-wrist-limits")
    assert code == 0 and out.split()[0] == "LEFTY,ABOVE,FLIP"
    code, out, _ = run(capsys, "ik", *values, "--all", "--json", "--no-wrist-limits")
    assert code == 0
    solutions = json.loads(out)["solutions"]
    assert [s["config"] for s in solutions] == [str(c) for c in ArmConfig.all()]
    for solution in solutions:
        np.testing.assert_allclose(
            arm.fk_matrix(np.radians(solution["joints_deg"])), loc.to_matrix(), atol=1e-9
        )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["ik", "5000", "0", "400", "0", "90", "0"], "outside the arm's reach"),
        (["ik", "0", "-150.051", "1000", "0", "90", "0"], "*Shoulder singularity*"),
    ],
)
def test_problems_give_one_line_and_exit_1(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    code, out, err = run(capsys, *argv)
    assert (code, out) == (1, "")
    assert message in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["fk", "0", "0", "0", "0", "x", "0"], "J5 is not a number: 'x'"),
        (["fk", "0", "0", "nan", "0", "0", "0"], "J3 must be finite"),
        (["ik", "600", "0", "600", "0", "90", "inf"], "T must be finite"),
        (["fk", "0", "0", "0", "0", "0", "0", "--tool", "1,2,3"], "--tool: a location needs 6"),
        (["fk", "0", "0", "0", "0", "0", "0", "--tool", "0,0,nan,0,0,0"], "--tool: "),
        (["fk", "0", "0", "0", "0", "0", "0", "--tool", "1e308,0,0,0,0,0"], "[-10000, 10000]"),
    ],
)
def test_bad_numbers_are_bad_usage_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    """README: 2 is bad usage; a number that is not a finite number is one (issue 11)."""
    code, out, err = run(capsys, *argv)
    assert (code, out) == (2, "")
    assert message in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["fk", "1", "2", "3"],
        ["ik", "1", "2", "3", "4", "5", "6", "--config", "UP"],
        ["ik", "1", "2", "3", "4", "5", "6", "--bogus"],
        [],
    ],
)
def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code, _, err = run(capsys, *argv)
    assert code == 2 and err


def test_installed_console_script() -> None:
    result = subprocess.run(
        [str(VALTER), "kin", "fk", "0", "90", "-90", "0", "0", "0"],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    x, y, z, *_ = (float(v) for v in result.stdout.split())
    assert (x, y, z) == pytest.approx((20.3, -150.05, 1535.4), abs=1e-3)
    help_text = subprocess.run(
        [str(VALTER), "kin", "--help"], capture_output=True, text=True, check=False, timeout=60
    )
    assert help_text.returncode == 0 and "Exit codes" in help_text.stdout
