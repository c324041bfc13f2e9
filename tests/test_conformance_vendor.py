"""protocols/conformance.md followed as a controller vendor would, commands and outputs
only: print the program, start the controller on it (valter-emulator stands in for the
vendor's controller), run the suite with --junit, read the exit code and the JUnit file."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from tests.conformance_controller import controller_running, starved_ms
from tests.scheduling import realtime
from valter.conformance.rules import checks_of

VALTER = [sys.executable, "-m", "valter.cli"]
ROOT = Path(__file__).resolve().parent.parent


def vendor_run(
    tmp_path, *emulator_flags: str, pause_s: float = 0.0
) -> tuple[int, ET.Element, str, float]:
    """The guide's commands; ``pause_s``: SIGSTOP the suite that long, 4 s into its run
    (inside the third session, the 3.5 s one), as a paused test PC would. Returns the exit
    code, the JUnit file, the table, and how late the emulator made its latest cycle or
    request (ms, its own summary: how much this machine starved it)."""
    program = tmp_path / "conform.v2"
    printed = subprocess.run(
        [*VALTER, "conformance", "--print-program"], capture_output=True, text=True, check=True
    )
    program.write_text(printed.stdout)
    with controller_running(program, 38400, *emulator_flags) as (port, summary):
        junit = tmp_path / "conf.xml"
        suite = subprocess.Popen(
            [
                *VALTER,
                "conformance",
                "--role",
                "controller",
                "--port",
                port,
                "--baud",
                "38400",
                "--junit",
                str(junit),
                *realtime(50),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        if pause_s:
            time.sleep(4.0)
            suite.send_signal(signal.SIGSTOP)
            time.sleep(pause_s)
            suite.send_signal(signal.SIGCONT)
        out, _ = suite.communicate(timeout=240)
    return suite.returncode, ET.parse(junit).getroot(), out, starved_ms(summary)


# its timing verdicts judge the processes: run alone (make test). CI once saw a request 10.1 ms
# late while the emulator's start lateness stayed under 5 ms (its request lateness, which
# follows the request to the pty, did not exist yet)
@pytest.mark.wallclock
def test_every_verdict_names_a_rule_of_the_spec_and_the_exit_code_matches(tmp_path):
    # the test PC pauses 300 ms mid-run (README: "reports a paused machine as inconclusive
    # (exit 3) rather than as a failure"); the controller may time out (CYC-5 stops the
    # program), and every check is still listed (section 4)
    code, suite, table, late_ms = vendor_run(tmp_path, pause_s=0.3)
    spec = (ROOT / "protocols" / "val2-alter.md").read_text()
    cases = list(suite.iter("testcase"))
    assert cases and int(suite.get("tests")) == len(cases)
    assert len(cases) == len(checks_of("controller")) - 1, table  # all but version_end
    assert "STALLED" in table, table
    failed = [line.split()[1] for line in table.splitlines() if line.startswith("FAILED ")]
    if late_ms > 5.0:  # this machine starved the emulator too (its own figure): its timing
        # may fail, nothing else (a time-out its late requests led to included: section 2)
        assert set(failed) <= {"TIM-3", "TIM-6", "CYC-3"}, table
        assert not failed or "NOTE: " in table, table
    else:
        assert code == 3 and not failed, table
    for case in cases:  # "rule: the rule of protocols/val2-alter.md the check verifies"
        rule = case.get("name").split()[0]
        assert f"**{rule}**" in spec, rule
    failures = [c.find("failure").get("message") for c in cases if c.find("failure") is not None]
    for message in failures:
        assert message.split(":")[0] in spec
        assert f"FAILED {message.split(':')[0]}" in table
    # exit codes: 1 a required check failed, else 0 all passed or 3 not all judged
    assert code in ((1,) if failures else (0, 3)), table
    for case in cases:  # a check not judged says why: the machine stalled, or not reached
        skipped = case.find("skipped")
        if skipped is not None:
            assert skipped.get("message").startswith(("stalled", "not-run")), skipped.attrib


def test_a_controller_breaking_a_rule_fails_naming_it(tmp_path):
    code, suite, table, _ = vendor_run(tmp_path, "--break-wrong-cycle", "2")
    assert code == 1
    messages = [
        case.find("failure").get("message")
        for case in suite.iter("testcase")
        if case.find("failure") is not None
    ]
    assert any(m.startswith("CYC-1") for m in messages), messages
    assert "FAILED CYC-1" in table
