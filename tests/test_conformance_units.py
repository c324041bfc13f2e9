"""The suite's own parts, deterministically: verdicts and exit codes, JUnit XML, the line
model's arrival stamps, the rule-breaking faults' frame rewriting."""

from __future__ import annotations

import json
from xml.etree import ElementTree as ET

import pytest

from emulator.faults import LineFaultRates, LineFaults, RuleFaults, split_frames
from valter.conformance.line import Line
from valter.conformance.report import CheckResult, Report, Verdict
from valter.protocol import AlterMode, AlterStart, CycleRequest, decode
from valter.protocol.ddcmp import ControlFrame, ControlType, DataFrame, Framer


def result(verdict: Verdict, required: bool = True) -> CheckResult:
    return CheckResult("requests", "session", "CYC-1", "requests", verdict, "d", required)


@pytest.mark.parametrize(
    ("verdicts", "code"),
    [
        ([Verdict.PASS, Verdict.PASS], 0),
        ([Verdict.PASS, Verdict.FAIL], 1),
        ([Verdict.STALLED, Verdict.FAIL], 1),
        ([Verdict.PASS, Verdict.STALLED], 3),
        ([Verdict.PASS, Verdict.NOT_RUN], 3),
        ([], 3),
    ],
)
def test_exit_code_follows_the_required_verdicts(verdicts, code):
    report = Report("controller", "/dev/x", 19200, [result(v) for v in verdicts])
    assert report.exit_code() == code
    assert json.loads(report.to_json())["exit_code"] == code


def test_an_informational_check_does_not_change_the_exit_code():
    report = Report("host", "/dev/x", 9600, [result(Verdict.PASS), result(Verdict.FAIL, False)])
    assert report.exit_code() == 0


def test_junit_names_the_rule_of_each_failure():
    report = Report(
        "controller",
        "/dev/x",
        19200,
        [result(Verdict.PASS), result(Verdict.FAIL), result(Verdict.STALLED)],
    )
    suite = ET.fromstring(report.junit())
    assert suite.get("tests") == "3" and suite.get("failures") == "1"
    cases = suite.findall("testcase")
    assert cases[1].find("failure").get("message").startswith("CYC-1")
    assert cases[2].find("skipped").get("message").startswith("stalled")
    report.notes.append("a note")
    table = report.table()
    assert "FAILED CYC-1 requests: requests: d" in table and "1 stalled" in table
    assert table.splitlines()[0].split()[:5] == ["verdict", "rule", "area", "check", "title"]
    assert table.splitlines()[-1] == "NOTE: a note"
    assert json.loads(report.to_json())["notes"] == ["a note"]


def test_received_bytes_are_stamped_at_line_speed(tmp_path):
    line = Line(9600, pty_link=tmp_path / "l")
    try:
        frame = DataFrame(num=1, resp=0, data=AlterStart(AlterMode(3)).encode()).encode()
        tb = 10 / 9600
        # written at once (an unpaced peer): byte i no earlier than read time + i * tb
        rx = line._received(frame, 100.0)
        assert len(rx) == 1 and isinstance(rx[0].item, DataFrame)
        assert rx[0].first == pytest.approx(100.0)
        assert rx[0].last == pytest.approx(100.0 + (len(frame) - 1) * tb)
        # the next frame read at once after: it waits for the line, as on a real wire
        ack = ControlFrame(ControlType.ACK, resp=1).encode()
        rx = line._received(ack, 100.001)
        assert rx[0].first == pytest.approx(100.0 + len(frame) * tb)
        # read much later: stamped by the read time
        rx = line._received(ack, 200.0)
        assert rx[0].first == pytest.approx(200.0) and rx[0].last == pytest.approx(200 + 7 * tb)
    finally:
        line.close()


def test_the_paced_line_never_delivers_faster_than_the_wire(tmp_path):
    import contextlib
    import os
    import time

    line = Line(9600, pty_link=tmp_path / "l")
    fd = os.open(tmp_path / "l", os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        start = time.monotonic()
        done_at = line.send(bytes(48)).planned
        got = b""
        while len(got) < 48:
            line.poll(0.001)
            with contextlib.suppress(BlockingIOError):
                got += os.read(fd, 64)
        elapsed = time.monotonic() - start
        assert done_at - start == pytest.approx(0.05, abs=0.002)  # 48 bytes at 9600 8N1
        assert elapsed >= 0.049  # the last byte is not handed over before its time
    finally:
        os.close(fd)
        line.close()


def _frames(*payloads: bytes, acks: int = 0) -> bytes:
    data = b"".join(DataFrame(num=i + 1, resp=0, data=p).encode() for i, p in enumerate(payloads))
    return data + ControlFrame(ControlType.ACK, resp=3).encode() * acks


def test_wrong_cycle_fault_rewrites_one_request_with_valid_crcs():
    faults = LineFaults(LineFaultRates(), 0, RuleFaults(wrong_cycle_at=2))
    wire = _frames(CycleRequest(7).encode(), CycleRequest(8).encode(), CycleRequest(9).encode())
    ((_, out),) = faults.apply(wire, 0.0)
    cycles = [decode(item.data).cycle for item in Framer().feed(out)]
    assert cycles == [7, 9, 9]
    assert faults.counts.rules_broken == 1


def test_drop_acks_fault_removes_only_ack_frames():
    faults = LineFaults(LineFaultRates(), 0, RuleFaults(drop_acks=True))
    ((_, out),) = faults.apply(_frames(CycleRequest(1).encode(), acks=2), 0.0)
    assert [type(f).__name__ for f in Framer().feed(out)] == ["DataFrame"]
    assert len(split_frames(out)) == 1


def test_late_first_request_fault_holds_the_first_request_of_each_session():
    faults = LineFaults(LineFaultRates(), 0, RuleFaults(late_first_request_s=0.04))
    start = AlterStart(AlterMode(3)).encode()
    assert faults.apply(_frames(start), 1.0)[0][0] == 1.0
    assert faults.apply(_frames(CycleRequest(1).encode()), 1.028)[0][0] == pytest.approx(1.068)
    assert faults.apply(_frames(CycleRequest(2).encode()), 1.1)[0][0] == 1.1  # not held again
    with pytest.raises(ValueError, match="late first request"):
        RuleFaults(late_first_request_s=0)


def test_the_controllers_view_classifies_each_miss_by_cause(tmp_path):
    """CYC-3: on time when the reply's last byte is on the line by the boundary it is
    applied at (L cycles after its request's) less g = 1 ms; a miss is the suite's own when
    its request went out late, the host's otherwise."""
    from valter.conformance.as_controller import ControllerRole, Cycle, Session
    from valter.conformance.line import Tx
    from valter.protocol import AlterData

    line = Line(19200, pty_link=tmp_path / "l")
    try:
        role = ControllerRole(line, Report("host", "x", 19200))
        lead, t = role.budget.reply_lead, 0.028
        wire = role.budget.request_wire_s
        session = Session(0, AlterStart(AlterMode(3), reply_lead=lead))

        def cycle(k: int, req_late: float, reply_last: float | None) -> Cycle:
            c = Cycle(k, boundary=k * t, req=Tx(k * t + wire + req_late))
            if reply_last is not None:
                c.replies.append((AlterData(k), reply_last - 0.011, reply_last))
            return c

        due = lead * t - 0.001
        session.cycles = [
            cycle(0, 0.0, 0 * t + due),  # exactly on time
            cycle(1, 0.0, 1 * t + due + 0.0005),  # 0.5 ms late: the host's miss
            cycle(2, 0.010, 2 * t + due + 0.001),  # request 10 ms late: the suite's
            cycle(3, 0.0, None),  # no reply: the host's
        ]
        seen = role.observe([session])
        assert {k: len(v) for k, v in seen.causes.items()} == {
            "host_stall": 0,
            "controller_late": 1,
            "host": 2,
        }
        figures = seen.figures(4, role.budget)
        assert figures["misses"] == {"host_stall": 0, "controller_late": 1, "host": 2}
        assert figures["reply_last_ms"]["p50"] is not None
    finally:
        line.close()


def test_the_vendor_guide_explains_every_check_with_its_rule():
    from pathlib import Path

    from valter.conformance.rules import ROLES, RULES

    guide = (Path(__file__).resolve().parent.parent / "protocols" / "conformance.md").read_text()
    for check, (rule, _) in RULES.items():
        roles = ROLES[check]
        role = "both" if len(roles) == 2 else roles[0]
        assert f"| `{check}` | {rule} | {role} |" in guide, check
