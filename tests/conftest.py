"""Fixtures shared by test files: runs that several files assert on, made once."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.gateway_process_rig import rig  # noqa: F401 (the gateway process tests' fixture)

#: fixtures that cost tens of seconds each (lockstep demos, end-to-end scans): under
#: pytest-xdist (``make test`` runs two workers) a session- or module-scoped fixture runs
#: once per worker that gets a test using it, so the tests that use one of these go to one
#: worker (the security loop's two runs were once made on both, 50 s of a worker)
SESSION_RUNS = ("demo_run", "panel_e2e")  # below
MODULE_RUNS = (
    "baseline", "attacked",  # tests/test_security_loop.py
    "rod",  # tests/test_register_cli.py
    "runs",  # tests/test_gateway_emulator.py
)  # fmt: skip


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        used = set(getattr(item, "fixturenames", ()))
        session = [name for name in SESSION_RUNS if name in used]
        if session:
            item.add_marker(pytest.mark.xdist_group(session[0]))
        elif used.intersection(MODULE_RUNS):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory) -> Path:
    """``valter demo --rings 4 --out DIR`` (lockstep, with and without ALTER; the C-scan of
    the corrected scan), run once for every test that reads what it wrote; returns DIR. The
    run's own exit code, stdout and stderr are in ``DIR/../demo.*``. (The corrected run's
    summary, C-scan and flaws are byte-identical to those of ``--skip-uncorrected``.)"""
    out = tmp_path_factory.mktemp("demo") / "demo-out"
    result = subprocess.run(
        [sys.executable, "-m", "valter.cli", "demo", "--rings", "4", "--out", str(out)],
        capture_output=True, text=True, timeout=400, check=False,
    )  # fmt: skip
    (out.parent / "demo.stdout").write_text(result.stdout)
    (out.parent / "demo.stderr").write_text(result.stderr)
    (out.parent / "demo.rc").write_text(str(result.returncode))
    return out


@pytest.fixture(scope="session")
def panel_e2e(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """``valter plan parts --out DIR/parts`` then ``valter plan e2e DIR/parts/panel.stl
    --at 500,0,200 --yaw 90 --index 60 --out DIR/e2e`` (its registration is ``valter
    register``'s with the same part, placement and default true offset 3,-4,0 mm and tilt
    1.8,2.4 deg, written to ``DIR/e2e/register/``), run once for the tests that read it;
    returns DIR and the e2e run's result. A timeout is a guard against a hang, not a
    measurement: a loaded host is slow."""
    root = tmp_path_factory.mktemp("panel")
    made = _valter("plan", "parts", "--out", str(root / "parts"), timeout=120)
    assert made.returncode == 0, made.stderr
    result = _valter(
        "plan", "e2e", str(root / "parts" / "panel.stl"), "--at", "500,0,200", "--yaw",
        "90", "--index", "60", "--out", str(root / "e2e"), timeout=900,
    )  # fmt: skip
    return root, result


def _valter(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "valter.cli", *args],
        capture_output=True, text=True, timeout=timeout, check=False,
    )  # fmt: skip
