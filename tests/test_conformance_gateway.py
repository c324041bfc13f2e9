"""``valter conformance --role host`` against valter-gateway on a paced pty.

The suite creates the pty (``--pty-link``) and plays the controller; the gateway opens the
link as its ``--port`` and answers with zero increments (``--no-correct``: no sensor is
needed to judge the protocol). At each rate of PHY-2 the suite must pass, a stall of this
machine being the only acceptable reason for a check not to (exit 3).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import warnings

import pytest

from tests.scheduling import realtime
from valter.bus import free_port

#: their verdicts judge several processes on the wall clock: run alone (make test)
pytestmark = pytest.mark.wallclock

VALTER = [sys.executable, "-m", "valter.cli"]
GATEWAY = [sys.executable, "-m", "gateway.cli"]


def run_against_gateway(tmp_path, baud: int, *extra: str) -> tuple[dict, dict]:
    """The suite's JSON result and the gateway's own summary (its --json-summary)."""
    link = tmp_path / "serial"
    suite = subprocess.Popen(
        [
            *VALTER,
            "conformance",
            "--role",
            "host",
            "--pty-link",
            str(link),
            "--baud",
            str(baud),
            "--json",
            *realtime(51),  # the suite is the controller: the most punctual clock
            "--junit",
            str(tmp_path / "junit.xml"),
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 20
    while not link.is_symlink():
        assert time.monotonic() < deadline and suite.poll() is None, suite.stderr.read()
        time.sleep(0.05)
    gateway = subprocess.Popen(
        [
            *GATEWAY,
            "--port",
            str(link),
            "--baud",
            str(baud),
            "--no-correct",  # conformance.md section 3: zeros, no ALTER_END for want of samples
            *realtime(50),
            "--listen",
            f"tcp/127.0.0.1:{free_port()}",
            "--reopen-max-s",
            "0.2",
            "--json-summary",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        out, err = suite.communicate(timeout=300)
    finally:
        gateway.terminate()
        summary_lines = [
            x for x in gateway.communicate(timeout=20)[0].splitlines() if x.startswith("{")
        ]
        if suite.poll() is None:
            suite.kill()
            suite.communicate()
    assert suite.returncode in (0, 1, 3), err[-2000:]
    result = json.loads(out)
    assert result["exit_code"] == suite.returncode
    assert (tmp_path / "junit.xml").read_text().startswith("<?xml")
    return result, json.loads(summary_lines[-1]) if summary_lines else {}


#: the host-role checks a loaded machine cannot fail: they judge what the gateway sent,
#: not when. Kept off the CPU past the next request, the gateway refuses the request it
#: has not answered (CYC-9, stale), so the checks that count replies (restart, duplicate,
#: reply_once, host_sessions), the REP timer and the deadline are then the machine's; and
#: misses the suite counts make it end a session by time-out (CYC-5), so the probes after
#: it (nak_recovery, version_refused, rep_answer) find no session to answer them.
TIMING_FREE = {"line_rate", "startup", "sequence", "echo", "host_quiet", "host_limits"}

#: the share of the sessions' time the gateway's own monitor may see it stalled (gaps of
#: 2.5 ms or more) and its timing still be judged. Measured with this test's run on this
#: project's VM, at the three rates: 0.0-2.2 % in six quiet runs; 7.7-23 % in six runs
#: beside two busy processes with suite and gateway on the normal scheduler (as where no
#: SCHED_FIFO is allowed: tests/scheduling.py)
LOADED_SHARE = 0.05


def loaded(gateway: dict, cycle_ms: float = 28.0) -> str:
    """Why this machine, not the gateway, decided the run's timing ("" if it did not):
    the gateway's stall monitor saw it stalled for more than :data:`LOADED_SHARE` of the
    sessions' time (its summary, docs/gateway.md "Summary")."""
    alter_ms, stalled_ms = gateway["cycles"] * cycle_ms, gateway["host_stall_total_ms"]
    if alter_ms and stalled_ms > LOADED_SHARE * alter_ms:
        return (
            f"the gateway was stalled {stalled_ms:.0f} ms of {alter_ms:.0f} ms of sessions "
            f"({gateway['host_stalls']} gaps, the longest {gateway['host_stall_worst_ms']} ms)"
        )
    return ""


@pytest.mark.parametrize("baud", [9600, 19200, 38400])
def test_the_gateway_passes_at_each_rate(tmp_path, baud):
    # 20 cycles per session keeps the run short; the 19200 run uses the default (56), so
    # that its five sessions carry more than 256 messages and the sequence numbers wrap
    extra = () if baud == 19200 else ("--cycles", "20")
    result, gateway = run_against_gateway(tmp_path, baud, *extra)
    observed = result["figures"]["controller_observed"]
    judged = [r for r in result["results"] if r["required"]]
    assert gateway, "valter-gateway printed no --json-summary line"
    why = loaded(gateway)
    if why:
        judged = [r for r in judged if r["check"] in TIMING_FREE]
        warnings.warn(f"{why}: timing-dependent checks not asserted at {baud} baud", stacklevel=1)
    failed = [f"{r['rule']} {r['check']}: {r['detail']}" for r in judged if r["verdict"] == "fail"]
    # A reply the gateway sent late while its own stall monitor saw this machine stall is
    # the machine's doing (the suite's monitor sees only its own process's gaps).
    explained = observed["misses"]["host"] > 0 and gateway["host_stalls"] > 0
    if explained:
        failed = [f for f in failed if not f.startswith("TIM-4 ")]
    assert not failed, (failed, gateway["host_stalls"])
    if why:
        return
    assert result["exit_code"] in (0, 3) or explained
    checks = {r["check"]: r for r in result["results"]}
    assert checks["host_sessions"]["verdict"] == "pass"  # five, each answered to its end
    assert observed["reply_first_ms"]["p50"] < observed["host_deadline_ms"]
    if baud == 19200:
        assert checks["seq_wrap"]["verdict"] == "pass"
