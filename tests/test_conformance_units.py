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


@pytest.mark.parametrize("role", ["controller", "host"])
def test_a_run_that_reaches_nothing_still_lists_every_check(tmp_path, role):
    """protocols/conformance.md section 4: the same rows in every run; a check the run never
    reached is NOT-RUN with the reason (JUnit: skipped), never missing and never FAIL.
    Here nothing answers on the line: the link never starts."""
    from valter.conformance.as_controller import ControllerRole
    from valter.conformance.as_host import HostRole
    from valter.conformance.rules import checks_of

    line = Line(38400, pty_link=tmp_path / "l")
    report = Report(role, "x", 38400)
    try:
        cls = HostRole if role == "controller" else ControllerRole
        suite = cls(line, report)

        def no_answer(timeout: float) -> bool:
            suite.check("startup", "link", False, "no answer")
            return False

        suite.startup = no_answer
        suite.run()
    finally:
        line.close()
    skip = {"version_end"} if role == "controller" else set()  # --last-session timeout
    listed = [r.check for r in report.results]
    assert sorted(listed) == sorted(c for c in checks_of(role) if c not in skip)
    rate = next(r for r in report.results if r.check == "line_rate")
    assert rate.verdict is Verdict.NOT_RUN and not rate.required  # nothing came: unmeasured
    others = [r for r in report.results[1:] if r is not rate]
    assert all(r.verdict is Verdict.NOT_RUN for r in others), others
    assert all(r.detail.startswith("the link never started (LNK-3)") for r in others)
    cases = ET.fromstring(report.junit()).findall("testcase")
    assert len(cases) == len(report.results)
    assert sum(c.find("skipped") is not None for c in cases) == len(others) + 1


class _EndingHost:
    """A host on the far end of the suite's pty (the shared reference Link): it answers
    the first ``answer`` requests of each session, then sends ALTER_END HOST_REQUEST."""

    def __init__(self, path, answer: int) -> None:
        import os
        import threading

        from valter.protocol import Link

        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        self.link = Link(rep_timeout=0.2)
        self.answer = answer
        self.got: list = []  # every message received, in order
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        import os
        import time

        from valter.protocol import AlterData, AlterEnd, EndReason, MessageReceived

        requests = 0
        self.link.start(time.monotonic())
        while not self.stop.is_set():
            try:
                data = os.read(self.fd, 4096)
            except BlockingIOError:
                data = b""
            now = time.monotonic()
            events = (self.link.receive(data, now) if data else []) + self.link.tick(now)
            for event in events:
                if not isinstance(event, MessageReceived):
                    continue
                msg = decode(event.payload)
                self.got.append(msg)
                if isinstance(msg, AlterStart):
                    requests = 0
                elif isinstance(msg, CycleRequest):
                    requests += 1
                    if requests <= self.answer:
                        self.link.send(AlterData(msg.cycle & 0xFF).encode(), now)
                    if requests == self.answer:
                        ending = AlterEnd(msg.cycle, EndReason.HOST_REQUEST)
                        self.link.send(ending.encode(), now)
            if out := self.link.data_to_send():
                os.write(self.fd, out)
            time.sleep(0.0005)

    def close(self) -> None:
        import os

        self.stop.set()
        self.thread.join(5)
        os.close(self.fd)


def test_the_suite_as_controller_ends_a_session_the_host_ends(tmp_path):
    """SES-5 (protocols/val2-alter.md): on the host's ALTER_END the controller expects no
    further reply and at the next boundary sends ALTER_END reason HOST_REQUEST, then a
    LOCATION_REPORT. A session the host ended is not one answered to its end: the suite's
    host_sessions check (SES-3: the host must answer the requests) fails and says so."""
    from valter.conformance.as_controller import ControllerRole
    from valter.protocol import AlterEnd, EndReason, LocationReport

    line = Line(38400, pty_link=tmp_path / "l")
    host = _EndingHost(tmp_path / "l", answer=5)
    try:
        report = Report("host", "x", 38400)
        role = ControllerRole(line, report, cycles=12)
        with role.stalls:
            assert role.startup(5.0)
            role._session(0, 0, 12)
            role.run_for(0.2)
        role._judge_clean()
    finally:
        host.close()
        line.close()
    got = host.got
    assert isinstance(got[0], AlterStart)
    requests = [m for m in got if isinstance(m, CycleRequest)]
    # the host's ALTER_END follows request 5; it reaches us before boundary 6 or 7
    assert 5 <= len(requests) <= 7, requests
    ends = [m for m in got if isinstance(m, AlterEnd)]
    assert [e.reason for e in ends] == [EndReason.HOST_REQUEST]
    assert ends[0].cycle == requests[-1].cycle  # MSG-10: the last cycle requested
    assert isinstance(got[-1], LocationReport) and got.index(ends[0]) == len(got) - 2
    check = next(r for r in report.results if r.check == "host_sessions")
    assert check.verdict is Verdict.FAIL and check.rule == "SES-3", check
    assert "the host ended it with ALTER_END" in check.detail, check.detail


def test_a_backlog_read_after_the_suites_own_stall_is_the_suites_delay(tmp_path):
    """conformance.md section 4: a lateness is the suite's when this machine stalled, and
    that counts the time the bytes that waited unread meanwhile are then stamped one after
    another (TIM-10). Requests of a paced controller due during a 300 ms stall, read at
    once when it ends: each one's lateness is the suite's; the same burst with no stall is
    the device's (an unpaced writer is judged at line speed)."""
    from valter.conformance.as_host import HostRole
    from valter.stall import Stall

    tb, t = 10 / 38400, 0.028
    request = DataFrame(num=1, resp=0, data=CycleRequest(5).encode()).encode()
    for stalled in (True, False):
        line = Line(38400, pty_link=tmp_path / f"l{stalled}")
        try:
            role = HostRole(line, Report("controller", "x", 38400))
            if stalled:  # the monitor's last wake before the stall and its first after
                role.stalls._ring.append(Stall(int(100.0e9), int(100.3e9)))
            rxs = line._received(request * 10, 100.3)  # due at 100.02, 100.048, ...
            rxs += line._received(request, 100.303)  # the next, read as it came
            boundaries = [100.02 + k * t for k in range(10)] + [100.3 - 0.002]
            for rx, boundary in zip(rxs, boundaries, strict=True):
                late = rx.first - boundary
                own = role.own_delay(boundary - 0.005, rx.first, rx.read, rx.chain)
                assert rx.chain == pytest.approx(100.3)  # one run of stamps, begun at 100.3
                if stalled:
                    assert own >= late > 0, (boundary, late, own)
                else:
                    assert own == 0.0
            assert rxs[-1].first == pytest.approx(100.3 + 10 * len(request) * tb)
        finally:
            line.close()


def test_a_device_at_another_rate_is_named(tmp_path):
    """PHY-2: both ends at the same rate. A paced device at 19200 read by a suite at 38400:
    its frames come in pieces at 19200's byte time; line_rate fails and names the rate."""
    from valter.conformance.as_host import HostRole

    line = Line(38400, pty_link=tmp_path / "l")
    try:
        role = HostRole(line, Report("controller", "x", 38400))
        frame = DataFrame(num=1, resp=0, data=CycleRequest(5).encode()).encode()
        tb, now = 10 / 19200, 50.0
        for _ in range(6):  # each frame in three reads, bytes at 19200's pace
            for piece in (frame[:10], frame[10:20], frame[20:]):
                now += len(piece) * tb
                line._received(piece, now)
            now += 0.01
        assert line.device_baud() == pytest.approx(19200, rel=0.2)
        role.check_rate()
    finally:
        line.close()
    (check,) = role.report.results
    assert check.check == "line_rate" and check.rule == "PHY-2"
    assert check.verdict is Verdict.FAIL and "19200" in check.detail, check.detail


def _timed_out(role, *, suite_stalled: bool):
    """A clean session of 20 requests on the 28 ms grid that the controller ended with
    ERROR REPLY_TIMEOUT (timeout_cycles 3: misses at boundaries 17-20). ``suite_stalled``:
    this machine stalled from boundary 16 on and the suite sent no reply to requests
    16-19; otherwise every reply was on the line in time (the controller's miscount)."""
    from valter.conformance.as_controller import READY_JOINTS, READY_LOCATION
    from valter.conformance.host_records import Session
    from valter.conformance.line import Tx
    from valter.protocol import AlterEnd, EndReason, Error, ErrorCode, LocationReport, Status
    from valter.stall import Stall

    tb, t, t0 = role.line.byte_s, 0.028, 100.0
    s = Session(0, "clean", AlterStart(AlterMode(3), first_cycle=0), t_start=t0 - 0.06)
    s.report, s.t_report = LocationReport(0, *READY_LOCATION, READY_JOINTS), t0 - 0.05
    s.report_times = (t0 - 0.06, t0 - 0.06, t0 - 0.06)
    for i in range(20):
        first = t0 + i * t + tb
        status = Status.MOVING | (Status.REPLY_MISSED if i >= 17 else 0)
        s.requests.append((CycleRequest(i, status), first, first + 18 * tb))
        s.reads.append((first, first))
        if not (suite_stalled and i >= 16):
            s.reply_end[i] = Tx(first + 40 * tb)
    end = t0 + 20 * t + 0.001
    s.errors.append((Error(20, ErrorCode.REPLY_TIMEOUT, 4), end))
    s.end, s.t_end, s.final_report = AlterEnd(19, EndReason.ERROR), end, True
    if suite_stalled:
        role.stalls._ring.append(Stall(int((t0 + 16 * t + 0.002) * 1e9), int((end + 0.3) * 1e9)))
    role.sessions.append(s)


@pytest.mark.parametrize("suite_stalled", [True, False])
def test_a_time_out_this_machine_caused_is_stalled_not_failed(tmp_path, suite_stalled):
    """conformance.md section 2: when this machine stalls long enough for the controller to
    time out during a clean session, SES-4 and SES-2 are STALLED (the sessions after it
    never run: NOT-RUN), not FAIL; the same time-out with every reply on time is the
    controller's (FAIL)."""
    from valter.conformance.as_host import HostRole

    line = Line(38400, pty_link=tmp_path / "l")
    try:
        role = HostRole(line, Report("controller", "x", 38400))
        _timed_out(role, suite_stalled=suite_stalled)
        role.versions.append(2)
        role._judge_sessions()
    finally:
        line.close()
    got = {r.check: r for r in role.report.results}
    if suite_stalled:
        for name in ("alter_end", "sessions", "no_miss"):
            assert got[name].verdict is Verdict.STALLED, got[name]
        assert "this machine caused" in got["sessions"].detail
        assert got["timeout"].verdict is Verdict.NOT_RUN  # the program stopped
        assert "the program stopped" in got["timeout"].detail
        assert not role.report.failures(), role.report.failures()
    else:
        failed = {r.check for r in role.report.failures()}
        assert {"alter_end", "sessions", "no_miss"} <= failed, failed
