"""A process stopped by SIGTERM stops however many signals come at once (valter.entry's
``stop_on_signals``, the sensor plugins): their handlers take no lock, so a signal that
comes while a handler runs cannot leave the process waiting for ever. Each case below
sends 300 SIGTERMs back to back to a process that has installed its handlers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from tests.processes import running
from valter.bus import free_port

BURST = 300
SIGTERM_BIT = 1 << (signal.SIGTERM - 1)  # in /proc/PID/status SigCgt


def _catches_sigterm(pid: int, timeout_s: float = 60.0) -> bool:
    """Whether process ``pid`` installs a SIGTERM handler within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with open(f"/proc/{pid}/status") as f:
            caught = next(line for line in f if line.startswith("SigCgt:"))
        if int(caught.split()[1], 16) & SIGTERM_BIT:
            return True
        time.sleep(0.01)
    return False


def _burst(pid: int) -> None:
    for _ in range(BURST):
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            return


def test_stop_on_signals_survives_a_burst_of_sigterms() -> None:
    """Before its handler took no lock, 3 of 30 such processes never ended."""
    code = (
        "from valter.entry import stop_on_signals\n"
        "stop = stop_on_signals()\n"
        "print('ready', flush=True)\n"
        "while not stop.wait(0.001):\n"  # timed waits: the loop the router runs
        "    pass\n"
        "print('stopped', flush=True)\n"
    )
    for _ in range(20):
        with running([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) as proc:
            assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
            _burst(proc.pid)
            out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0 and out == "stopped\n"


def test_a_sensor_plugin_ends_after_a_burst_of_sigterms() -> None:
    """The plugin's exit code is 0 after a stop signal (valter.sensors.plugin), here too."""
    argv = [sys.executable, "-m", "valter.sensors.ultrasound", "--robot", "t1", "--id", "s1",
            "--trigger", "truth", "--listen", f"tcp/127.0.0.1:{free_port()}"]  # fmt: skip
    for _ in range(5):
        with running(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
            assert _catches_sigterm(proc.pid)
            time.sleep(0.3)  # its worker opening the session meanwhile
            _burst(proc.pid)
            _, err = proc.communicate(timeout=15)
        assert proc.returncode == 0, err


def test_the_emulator_ends_with_exit_0_after_a_burst_of_sigterms() -> None:
    """The emulator takes its stop signals with the same ``SignalStop`` (its loop selects on
    it): exit 0 after a stop signal (docs/emulator.md), here too."""
    from tests.test_emulator_process_startup import Emulator

    for _ in range(3):
        emulator = Emulator("--no-truth")
        try:
            assert _catches_sigterm(emulator.proc.pid)
            _burst(emulator.proc.pid)
            assert emulator.wait() == 0
        finally:
            emulator.stop()
