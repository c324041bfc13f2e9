"""``--role controller``: the suite plays the host against a controller under test.

The controller runs :data:`valter.conformance.program.PROGRAM` (seven ALTER sessions,
back to back). The suite answers each session as :data:`~valter.conformance.program.SESSIONS`
plans it, then, with ALTER inactive, probes the link (queries, NAK, REP, duplicates, a
corrupted frame, a restart). Times are ``time.monotonic`` seconds, on the line
(:mod:`valter.conformance.line`).
"""

from __future__ import annotations

import struct
from collections import defaultdict

from valter.conformance.host_ends import EndVerdicts
from valter.conformance.host_link import IdleLinkChecks
from valter.conformance.host_probes import ProbeVerdicts
from valter.conformance.host_records import Session
from valter.conformance.host_verdicts import SessionVerdicts
from valter.conformance.line import Tx
from valter.conformance.program import SESSIONS
from valter.conformance.report import Verdict
from valter.conformance.rules import VERSION_ERROR
from valter.conformance.suite import Received, Suite
from valter.protocol import messages
from valter.protocol.ddcmp import ControlFrame, ControlType
from valter.protocol.timing import budget

ACK_LAG_SLACK_S = 0.005  # the suite acknowledged late when it took ack_delay + this


class HostRole(EndVerdicts, SessionVerdicts, ProbeVerdicts, IdleLinkChecks, Suite):
    role = "controller"

    def __init__(
        self, *args, start_wait_s: float = 30.0, gap_s: float = 3.0, last: str = "timeout", **kw
    ) -> None:
        """``last``: how the last session ends, ``timeout`` (the suite falls silent, CYC-5)
        or ``version`` (the suite sends ERROR VERSION, VER-4); either stops the program."""
        super().__init__(*args, **kw)
        if self.line.byte_s:  # the rate's timers (TIM-7, TIM-8), as a reference host has
            rate = budget(self.line.baud)
            self.peer.ack_delay, self.peer.rep_timeout = rate.ack_delay_s, rate.rep_timeout_s
        self.last = last
        self.not_applicable = ("timeout",) if last == "version" else ("version_end",)
        self.start_wait_s = start_wait_s
        self.gap_s = gap_s
        self.sessions: list[Session] = []
        self.session: Session | None = None
        self.later: list[tuple[float, object]] = []  # (when, message) replies sent late
        self.on_message = self._on_message
        self.problems: dict[str, list[str]] = defaultdict(list)
        self.excused: dict[str, list[str]] = defaultdict(list)  # problems this machine caused
        self.noted: dict[str, list[str]] = defaultdict(list)  # what another check judges
        self.stop_reason = ""  # why the program stopped early, when the suite knows
        self.versions: list[int] = []  # the version of each ALTER_START (17 bytes: 1)

    # --- the run (after the link's start-up: Suite.run) ----------------------------------

    def _run(self) -> None:
        self._sessions()
        self.dups_before_probes = len(self.peer.log.duplicates)
        with self.stalls_indexed():
            self._judge_reps()
            self._judge_sessions()
        self._idle_link_checks()
        self._restart_check()

    def _judge_reps(self) -> None:
        """LNK-14: no REP during the sessions, unless the suite itself acknowledged late
        (it was not scheduled: then the REP is not judged)."""
        reps = [
            rx
            for rx in self.controls
            if isinstance(rx.item, ControlFrame) and rx.item.type is ControlType.REP
        ]
        allowed = self.peer.ack_delay + ACK_LAG_SLACK_S
        lags = self.peer.log.ack_lags
        blamed, excused = [], 0
        for rx in reps:
            ours = [(t, a) for t, a in lags if t < rx.first and a - t > allowed]
            if ours or self.stalled(rx.first - 0.3, rx.last):
                excused += 1
            else:
                blamed.append(f"REP num {rx.item.num}")
        detail = (
            f"{len(blamed)} REPs while every message was acknowledged within "
            f"{1e3 * allowed:.0f} ms: {blamed[:3]}"
            if blamed
            else f"no REP the suite's own late acknowledgements do not explain ({excused} excused)"
        )
        result = self.check("rep_spurious", "link", not blamed, detail)
        if result is not None and not blamed and excused:
            result.verdict = Verdict.STALLED

    def pump(self, timeout: float) -> list[Received]:
        now = self.line.now()
        if self.later:
            self.later.sort(key=lambda x: x[0])
            when, message = self.later[0]
            if when <= now:
                self.later.pop(0)
                self.send(message)  # type: ignore[arg-type]
                return []
            timeout = min(timeout, when - now)
        return super().pump(timeout)

    def _sessions(self) -> None:
        wait = self.start_wait_s
        while len(self.sessions) < len(SESSIONS):
            count = len(self.sessions)
            if not self.wait(lambda n=count: len(self.sessions) > n, wait):
                break
            self.wait(lambda: self.session is None, 60.0)
            wait = self.gap_s

    # --- messages ------------------------------------------------------------------------

    def _on_message(self, rec: Received) -> None:
        msg, s = rec.message, self.session
        if s is not None and rec.payload[:1] == b"\x05":
            s.raw_errors.append(rec.payload)
        if msg is None and rec.payload[:1] == b"\x05":
            return  # an ERROR code this codec does not know (judged from the bytes)
        if msg is None and rec.payload[:1] == b"\x01" and len(rec.payload) >= 17:
            self._refuse_version(rec.payload)
            return
        if msg is None:
            self.problems["protocol_error"].append(f"undecodable message: {rec.error}")
            return
        if isinstance(msg, messages.AlterStart):
            self.versions.append(rec.payload[17] if len(rec.payload) > 17 else 1)
            if s is not None:
                self.problems["alter_end"].append(
                    f"session {s.index + 1}: ALTER_START before ALTER_END"
                )
                self._close()
            index = len(self.sessions)
            plan = SESSIONS[index] if index < len(SESSIONS) else "clean"
            if plan == "timeout":
                plan = self.last
            if not self.wants("session") and plan not in ("timeout", "version"):
                plan = "clean"
            self.session = Session(index, plan, msg, rec.last)
            self.sessions.append(self.session)
        elif s is None:
            if isinstance(msg, messages.CycleRequest):  # SES-2: requests only inside a session
                self.problems["requests"].append(
                    f"CYCLE_REQUEST of cycle {msg.cycle} outside any session"
                )
        elif isinstance(msg, messages.CycleRequest):
            s.requests.append((msg, rec.first, rec.last))
            s.reads.append((rec.read, rec.chain))
            self._answer(s, len(s.requests) - 1, msg)
        elif isinstance(msg, messages.LocationReport):
            if s.end is not None:
                s.final_report = True
                self._close()
            elif not s.requests and s.report is None:
                s.report, s.t_report = msg, rec.last
                s.report_times = (rec.first, rec.read, rec.chain)
        elif isinstance(msg, messages.AlterEnd):
            s.end, s.t_end = msg, rec.last
        elif isinstance(msg, messages.Error):
            s.errors.append((msg, rec.last))

    def _refuse_version(self, payload: bytes) -> None:
        """An ALTER_START of a version the suite's codec does not speak: refuse it as a
        version-2 host must (VER-3: ERROR VERSION, no reply to that session)."""
        version = payload[17] if len(payload) > 17 else 1
        self.versions.append(version)
        first = int.from_bytes(payload[15:17], "little")
        self.peer.send(struct.pack("<BHBh", 0x05, first, VERSION_ERROR, 2))
        self.problems["alter_start"].append(
            f"ALTER_START of protocol version {version} ({len(payload)} bytes) refused with "
            "ERROR VERSION (VER-3)"
        )

    def _close(self) -> None:
        self.session = None

    def _reply(self, s: Session, i: int, message: messages.AlterData) -> None:
        s.reply_end[i] = self.send(message)

    def _answer(self, s: Session, i: int, req: messages.CycleRequest) -> None:
        echo = req.cycle & 0xFF
        plan = s.plan
        if plan == "timeout":
            if i < 3:
                self._reply(s, i, messages.AlterData(echo))
            return
        if plan == "version":
            self._reply(s, i, messages.AlterData(echo))
            if i == 2:  # ERROR VERSION (code 11), arg = "our" version 1
                self.peer.send(struct.pack("<BHBh", 0x05, req.cycle, VERSION_ERROR, 1))
            return
        if plan != "probes" or s.host_end_sent is not None:
            self._reply(s, i, messages.AlterData(echo))
            return
        over = min(messages.STEP_MAX_MM, s.start.step_limit_mm + 0.5)
        if i == 6:  # late: complete only after the boundary it is due at
            due = s.boundary(i + s.start.reply_lead, self.line.byte_s) or self.line.now()
            wire = 21 * self.line.byte_s
            self.later.append((due + 0.002 - wire, messages.AlterData(echo)))
            s.reply_end[i] = Tx(due + 0.002)
            return
        dx = over if i == 8 else -over if i == 9 else 0.0
        self._reply(s, i, messages.AlterData(echo, dx=dx))
        if i == 2:
            self.send(messages.AlterData(echo))  # a second reply for the same cycle
        elif i == 4:
            self.send(messages.AlterData((echo + 9) & 0xFF))  # a cycle never requested
        elif i == 11:
            self.send(messages.AlterEnd(req.cycle, messages.EndReason.HOST_REQUEST))
            s.host_end_sent = i

    # --- judging the sessions ------------------------------------------------------------

    # --- link checks with ALTER inactive -------------------------------------------------
