"""``valter conformance --role controller`` against valter-emulator on a paced pty.

The emulator runs the suite's program in wall-clock mode (the timing checks need real
cycles) at each rate of PHY-2; the suite must pass, a stall of this machine being the only
acceptable reason for a check not to (exit 3, every open check ``stalled``). Against an
emulator started with a rule-breaking fault it must exit 1 naming that rule.
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import pytest

from tests.conformance_controller import controller_running, starved_ms
from tests.scheduling import realtime
from valter.conformance.program import PROGRAM

VALTER = [sys.executable, "-m", "valter.cli"]


def run_against_emulator(
    tmp_path, baud: int, *faults: str, only: tuple[str, ...] = (), suite: tuple[str, ...] = ()
) -> tuple[dict, dict]:
    """The suite's JSON result and the emulator's own summary (its lateness figures)."""
    program = tmp_path / "conform.v2"
    program.write_text(PROGRAM)
    with controller_running(program, baud, *faults) as (serial, summary):
        done = subprocess.run(  # the suite as a vendor runs it
            [
                *VALTER,
                "conformance",
                "--role",
                "controller",
                "--port",
                serial,
                "--baud",
                str(baud),
                "--json",
                *realtime(50),
                *(f"--only={a}" for a in only),
                *suite,
            ],
            capture_output=True,
            text=True,
            timeout=240,
        )
    assert done.returncode in (0, 1, 3), done.stderr[-2000:]
    result = json.loads(done.stdout)
    assert result["exit_code"] == done.returncode
    return result, summary


@pytest.mark.wallclock  # its timing verdicts judge the processes: run alone (make test)
@pytest.mark.parametrize("baud", [9600, 19200, 38400])
def test_the_emulator_passes_at_each_rate(tmp_path, baud):
    result, emulator = run_against_emulator(tmp_path, baud)
    starved = starved_ms(emulator)
    judged = [r for r in result["results"] if r["required"]]
    # The emulator measures how late it started each cycle and how late each request then
    # reached the pty (docs/emulator.md, "Wall"). When this machine starved it
    # for longer than the smallest host deadline the spec allows (5 ms, TIM-4), what timing
    # decides (misses, the time-outs and early session ends they cause) is the machine's
    # doing, not the code's: a real controller's clock is punctual. Then only the rules
    # timing cannot change are asserted, and the test says so.
    paused = result["figures"]["host_stalls"]["worst_ms"]  # what the suite's monitor saw
    loaded = starved > 5.0 or paused > 5.0
    if loaded:
        judged = [
            r
            for r in judged
            if (r["area"] == "link" and r["rule"] != "LNK-14")
            or r["rule"].startswith(("MSG-", "VER-", "SES-13"))
        ]
        warnings.warn(
            f"emulator made cycles up to {starved} ms late, the suite saw a "
            f"{paused:.1f} ms pause (machine loaded): "
            f"timing-dependent checks not asserted at {baud} baud",
            stacklevel=1,
        )
    failed = [f"{r['rule']} {r['check']}: {r['detail']}" for r in judged if r["verdict"] == "fail"]
    assert not failed, (failed, emulator.get("lateness"), emulator.get("request_lateness"))
    if loaded:
        return
    open_ = [
        f"{r['rule']} {r['check']}: {r['detail']}"
        for r in judged
        if r["verdict"] not in ("pass", "stalled")
    ]
    assert not open_, open_
    assert result["exit_code"] in (0, 3)  # 3 only when the suite saw the host stall
    checks = {r["check"]: r for r in result["results"]}
    # the sessions the issue names: ALTOFF directly followed by ALTON, five back to back
    assert checks["back_to_back"]["verdict"] in ("pass", "stalled")
    assert checks["sessions"]["verdict"] == "pass"
    assert checks["no_miss"]["figures"]["miss_controller"] == 0
    assert checks["no_miss"]["figures"]["miss_request_late"] == 0
    assert checks["line_rate"]["verdict"] == "pass", checks["line_rate"]  # PHY-2, same rate


@pytest.mark.parametrize(
    ("fault", "rule", "only"),
    [
        (("--break-wrong-cycle", "2"), "CYC-1", ("session",)),
        (("--break-drop-acks",), "LNK-15", ("link",)),
        (("--break-late-first-request", "40"), "TIM-6", ("timing",)),
        (("--break-version-1",), "VER-1", ("session",)),
    ],
)
def test_a_rule_breaking_emulator_fails_naming_the_rule(tmp_path, fault, rule, only):
    # a v1 controller never starts a session the suite accepts: do not wait 30 s for one
    suite = ("--start-wait-s", "8") if rule == "VER-1" else ()
    result, emulator = run_against_emulator(tmp_path, 19200, *fault, only=only, suite=suite)
    assert result["exit_code"] == 1
    failed = {r["rule"] for r in result["results"] if r["verdict"] == "fail"}
    assert rule in failed, (result["results"], emulator)


def test_error_version_from_the_host_ends_alter(tmp_path):
    result, emulator = run_against_emulator(
        tmp_path, 38400, only=("session",), suite=("--last-session", "version")
    )
    check = next(r for r in result["results"] if r["check"] == "version_end")
    if check["verdict"] == "not-run":
        # an earlier session ended early: only if the emulator ran late, or this machine
        # stalled the suite's replies (conformance.md section 2: a time-out of this
        # machine's misses is judged STALLED, not failed)
        stalled = [r["rule"] for r in result["results"] if r["verdict"] == "stalled"]
        assert starved_ms(emulator) > 5.0 or stalled, (check, result["results"])
        return
    assert check["rule"] == "VER-4" and check["verdict"] == "pass", check
