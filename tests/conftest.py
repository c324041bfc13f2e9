"""Fixtures shared by test files: runs that several files assert on, made once."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def demo_one_ring(tmp_path_factory) -> Path:
    """``valter demo --rings 1 --out DIR`` (lockstep, with and without ALTER), run once for
    every test that reads what it wrote; returns DIR. The run's own exit code, stdout and
    stderr are in ``DIR/../demo.*``."""
    out = tmp_path_factory.mktemp("demo") / "demo-out"
    result = subprocess.run(
        [sys.executable, "-m", "valter.cli", "demo", "--rings", "1", "--out", str(out)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    (out.parent / "demo.stdout").write_text(result.stdout)
    (out.parent / "demo.stderr").write_text(result.stderr)
    (out.parent / "demo.rc").write_text(str(result.returncode))
    return out
