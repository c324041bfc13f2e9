"""The suite's behaviour on what an outside engineer found running it from the docs
(protocols/conformance.md): every check listed in every run, the host's ALTER_END obeyed,
the suite's own pause reported as STALLED, a device at another rate named."""

from __future__ import annotations

from xml.etree import ElementTree as ET

import pytest

from valter.conformance.line import Line
from valter.conformance.report import Report, Verdict
from valter.protocol import AlterMode, AlterStart, CycleRequest, decode
from valter.protocol.ddcmp import DataFrame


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


def _timed_out(role, case: str):
    """A clean session of 20 requests on the 28 ms grid that the controller ended with
    ERROR REPLY_TIMEOUT (timeout_cycles 3: misses at boundaries 17-20). ``case``:
    ``stalled``, this machine stalled from boundary 16 on and the suite sent no reply to
    requests 16-19; ``late_requests``, requests 16-19 reached the line 40 ms after their
    boundaries (a starved controller); ``miscount``, every reply was on the line in time;
    ``unflagged``, as ``miscount`` but no request carried REPLY_MISSED; ``last_miscount``,
    this machine stalled over boundaries 16-17 (no reply to requests 16 and 17) and the
    reply due at boundary 20 was on time; ``went_on``, as ``miscount`` with a session after
    it (the program did not stop)."""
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
        first = t0 + i * t + tb + (0.040 if case == "late_requests" and i >= 16 else 0.0)
        missed = i >= 17 and case != "unflagged"
        status = Status.MOVING | (Status.REPLY_MISSED if missed else 0)
        s.requests.append((CycleRequest(i, status), first, first + 18 * tb))
        s.reads.append((first, first))
        unanswered = (case == "stalled" and i >= 16) or (case == "last_miscount" and i in (16, 17))
        if not unanswered:
            s.reply_end[i] = Tx(first + 40 * tb)
    end = t0 + 20 * t + 0.001
    s.errors.append((Error(20, ErrorCode.REPLY_TIMEOUT, 4), end))
    s.end, s.t_end, s.final_report = AlterEnd(19, EndReason.ERROR), end, True
    stall_end = {"stalled": end + 0.3, "last_miscount": t0 + 17.9 * t}.get(case)
    if stall_end is not None:
        role.stalls._ring.append(Stall(int((t0 + 16 * t + 0.002) * 1e9), int(stall_end * 1e9)))
    role.sessions.append(s)
    if case == "went_on":
        role.sessions.append(Session(1, "clean", s.start, t_start=end + 0.1))


@pytest.mark.parametrize(
    "case", ["stalled", "late_requests", "miscount", "unflagged", "last_miscount", "went_on"]
)
def test_a_time_out_is_judged_by_whose_misses_led_to_it(tmp_path, case):
    """conformance.md section 2: when this machine stalls long enough for the controller to
    time out during a clean session, SES-4 and SES-2 are STALLED (the sessions after it
    never run: NOT-RUN), not FAIL. When the misses were the controller's (its requests
    late, or on-time replies counted as missed), CYC-3 fails on them and the time-out,
    which CYC-5 demands, fails no other check, and its last miss (which no request carries)
    counts for CYC-3 too; a time-out without the misses flagged (CYC-4), or after which the
    program went on, fails SES-4."""
    from valter.conformance.as_host import HostRole

    line = Line(38400, pty_link=tmp_path / "l")
    try:
        role = HostRole(line, Report("controller", "x", 38400))
        _timed_out(role, case)
        role.versions.append(2)
        role._judge_sessions()
    finally:
        line.close()
    got = {r.check: r for r in role.report.results}
    failed = {r.check for r in role.report.failures()}
    if case in ("unflagged", "went_on"):
        why = "did not carry REPLY_MISSED" if case == "unflagged" else "the program went on"
        assert "alter_end" in failed and why in got["alter_end"].detail, got["alter_end"]
        return
    assert got["timeout"].verdict is Verdict.NOT_RUN  # the program stopped
    assert "the program stopped" in got["timeout"].detail
    if case == "stalled":
        for name in ("alter_end", "sessions", "no_miss"):
            assert got[name].verdict is Verdict.STALLED, got[name]
        assert "this machine caused" in got["sessions"].detail
        assert not failed, role.report.failures()
        return
    cause = "request_late" if case == "late_requests" else "controller"
    assert failed == ({"no_miss", "request_grid"} if case == "late_requests" else {"no_miss"})
    blamed = 1 if case == "last_miscount" else 4  # the time-out's own boundary included
    assert f"{blamed} {cause}" in got["no_miss"].detail, got["no_miss"].detail
    assert got["alter_end"].verdict is Verdict.PASS and "see CYC-3" in got["alter_end"].detail
    assert got["sessions"].verdict is Verdict.NOT_RUN, got["sessions"]
    assert f"not all this machine's ({cause}" in got["sessions"].detail
