"""A plugin process ends after SIGTERM even when its work never returns (docs: the
plugin's exit codes in valter.sensors.plugin): within 3 s of the signal it writes its
threads' stacks to stderr and exits 1, so no run leaves a sensor behind."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

from tests.processes import running
from valter.bus import free_port

DEADLINE_S = 3.0  # as documented


def test_a_plugin_blocked_in_measure_exits_1_with_its_stacks_after_sigterm() -> None:
    argv = [sys.executable, "-m", "tests.stuck_sensor", "--robot", "t1", "--id", "s1",
            "--listen", f"tcp/127.0.0.1:{free_port()}"]  # fmt: skip
    with running(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) as proc:
        lines: list[str] = []
        measuring = threading.Event()

        def read() -> None:
            for line in proc.stderr:
                lines.append(line)
                if line.startswith("measuring"):
                    measuring.set()

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        assert measuring.wait(60), "".join(lines)
        proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        code = proc.wait(timeout=DEADLINE_S + 30)
        took = time.monotonic() - sent
        reader.join(10)
    err = "".join(lines)
    assert code == 1, err
    assert took >= DEADLINE_S - 0.1, (took, err)
    assert "3 s after the stop signal" in err
    assert "in measure" in err and "stuck_sensor.py" in err  # the stuck thread's stack
