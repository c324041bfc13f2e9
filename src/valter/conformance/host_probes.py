"""``--role controller``: the verdicts on the probe session (duplicate, wrong-cycle and
late replies, the step limit, the host's ALTER_END) and on the last session (time-out,
CYC-5, or ERROR VERSION, VER-4).
"""

from __future__ import annotations

from valter.conformance.host_records import Session
from valter.conformance.rules import VERSION_ERROR
from valter.protocol.messages import (
    EndReason,
    ErrorCode,
    Status,
)


class ProbeVerdicts:
    """Mixed into :class:`HostRole`; uses its line, station, report and sessions."""

    def _probe_session(self, plan: str) -> Session | None:
        return next((s for s in self.sessions if s.plan == plan), None)

    def _status_at(self, s: Session, index: int) -> Status | None:
        return s.requests[index][0].status if index < len(s.requests) else None

    def _judge_probes(self) -> None:
        s = self._probe_session("probes")
        if s is None:
            for name in ("duplicate_reply", "bad_cycle", "late_reply", "step_limit", "host_end"):
                why = f" ({self.stop_reason})" if self.stop_reason else ""
                self.check(name, "session", None, f"the probe session (6th) never started{why}")
            return
        lead = s.start.reply_lead
        errors = [e for e, _ in s.errors]
        bad = [e for e in errors if e.code is ErrorCode.BAD_CYCLE]
        others = [e for e in errors if e.code is not ErrorCode.BAD_CYCLE]
        status = self._status_at(s, 2 + lead)
        self.check(
            "duplicate_reply",
            "session",
            None if status is None else not others and not status & Status.REPLY_MISSED,
            f"errors {[e.code.name for e in others]}, status of cycle applied: {status!r}",
        )
        want = None if len(s.requests) <= 4 else (s.requests[4][0].cycle + 9) & 0xFF
        self.check(
            "bad_cycle",
            "session",
            None if want is None else [e.arg for e in bad] == [want],
            f"BAD_CYCLE args {[e.arg for e in bad]}; expected [{want}]",
        )
        status = self._status_at(s, 6 + lead)
        window = (s.requests[6][1], s.requests[6 + lead][2]) if status is not None else None
        self.check(
            "late_reply",
            "session",
            None if status is None else bool(status & Status.REPLY_MISSED),
            f"cycle of the late reply flagged {status!r}",
            window=window,
        )
        clamped = [self._status_at(s, k + lead) for k in (8, 9)]
        seen = [st for st in clamped if st is not None]
        missed = [st for st in seen if st & Status.REPLY_MISSED]
        ok = any(st & Status.STEP_CLAMPED for st in seen)
        verdict = None if not seen else ok or (None if len(missed) == len(seen) else False)
        self.check(
            "step_limit",
            "session",
            verdict,
            f"statuses after increments of +-{s.start.step_limit_mm + 0.5:g} mm "
            f"(limit {s.start.step_limit_mm:g}): {seen!r}"
            + ("; both replies missed (not judged)" if seen and len(missed) == len(seen) else ""),
        )
        if s.host_end_sent is None:
            self.check("host_end", "session", None, "the session ended before the probe")
        else:
            sent_cycle = s.requests[s.host_end_sent][0].cycle
            ok = s.end is not None and s.end.reason is EndReason.HOST_REQUEST and s.final_report
            after = len(s.requests) - 1 - s.host_end_sent
            self.check(
                "host_end",
                "session",
                ok and after <= 2,
                f"ALTER_END {s.end.reason.name if s.end else 'missing'} "
                f"{after} requests after ours at cycle {sent_cycle}",
            )

    def _judge_version(self) -> None:
        s = self._probe_session("version")
        if s is None:
            why = f" ({self.stop_reason})" if self.stop_reason else ""
            self.check("version_end", "session", None, f"the last session never started{why}")
            return
        errors = [p for p in s.raw_errors if len(p) == 6 and p[3] == VERSION_ERROR]
        args = [int.from_bytes(p[4:6], "little", signed=True) for p in errors]
        ok = args == [2] and s.end is not None and s.end.reason is EndReason.ERROR
        self.check(
            "version_end",
            "session",
            ok and s.final_report,
            f"ERROR VERSION args {args} (expected [2]); ALTER_END "
            f"{s.end.reason.name if s.end else 'missing'}; report "
            f"{'sent' if s.final_report else 'missing'}",
        )

    def _judge_timeout(self) -> None:
        if self.last == "version":
            self._judge_version()
            return
        s = self._probe_session("timeout")
        if s is None:
            why = f" ({self.stop_reason})" if self.stop_reason else ""
            self.check("timeout", "session", None, f"the time-out session (7th) never started{why}")
            return
        tmo, lead = s.start.timeout_cycles, s.start.reply_lead
        flagged = [i for i, (r, _, _) in enumerate(s.requests) if r.status & Status.REPLY_MISSED]
        expected = list(range(3 + lead, 3 + lead + tmo))
        codes = [e for e, _ in s.errors if e.code is ErrorCode.REPLY_TIMEOUT]
        tail = [i for i in flagged if i >= 3 + lead]  # earlier misses: the timing checks
        ok = (
            tail == expected
            and len(codes) == 1
            and codes[0].arg == tmo + 1
            and s.end is not None
            and s.end.reason is EndReason.ERROR
            and s.final_report
        )
        self.check(
            "timeout",
            "session",
            ok,
            f"REPLY_MISSED on requests {tail} (expected {expected}); REPLY_TIMEOUT "
            f"args {[e.arg for e in codes]} (expected [{tmo + 1}]); ALTER_END "
            f"{s.end.reason.name if s.end else 'missing'}; report "
            f"{'sent' if s.final_report else 'missing'}",
            window=(s.t_start, s.t_end or self.line.now()),
        )
