"""valter-emulator as the controller under test of ``valter conformance --role controller``
(the process tests of the suite: test_conformance_emulator.py, test_conformance_vendor.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tests.scheduling import realtime

EMULATOR = [sys.executable, "-m", "emulator.cli"]


@contextmanager
def controller_running(program: Path, baud: int, *flags: str) -> Iterator[tuple[str, dict]]:
    """The emulator on a paced pty at ``baud``, in wall-clock mode (the timing checks need
    real cycles), executing program ``conform`` of the file ``program``, with real-time
    priority (protocols/conformance.md section 1: a device on the same PC gets it too) and
    ``flags``. Yields its serial port (its first stdout line) and a dict that holds its
    summary event (how late it started its cycles and its requests reached the pty) once
    it is stopped, at the exit."""
    emulator = subprocess.Popen(
        [
            *EMULATOR, "--pty", "--no-truth", "--clock", "wall", "--baud", str(baud),
            "--program", str(program), "--execute", "conform", "--json-events",
            *realtime(51),  # the controller: the most punctual clock of the run
            *flags,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )  # fmt: skip
    summary: dict = {}
    try:
        yield json.loads(emulator.stdout.readline())["serial"], summary
    finally:
        emulator.terminate()
        for line in emulator.communicate(timeout=20)[0].splitlines():
            if line.startswith("{") and (event := json.loads(line)).get("event") == "summary":
                summary.update(event)


def starved_ms(summary: dict) -> float:
    """How late, at worst, the emulator's own process made a cycle (ms, its summary, docs/
    emulator.md "Wall"): its start (``lateness``) or its request's first byte reaching
    the pty (``request_lateness``: the cycle's work and the paced hand-over included)."""
    return max(summary.get(k, {}).get("max_ms", 0.0) for k in ("lateness", "request_lateness"))
