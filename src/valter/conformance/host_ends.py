"""``--role controller``: the verdict on how each clean session ended: ALTOFF's ALTER_END
(SES-4), or the controller's time-out (CYC-5, SES-6), judged by whose misses led to it.
"""

from __future__ import annotations

from valter.conformance.host_records import Session
from valter.conformance.host_verdicts import SUITES_CAUSES
from valter.protocol.messages import EndReason, ErrorCode, Status


class EndVerdicts:
    """Mixed into :class:`HostRole` before :class:`SessionVerdicts`, whose miss causes
    it uses."""

    def _time_out_misses(self, s: Session) -> list[int] | None:
        """The boundaries (request indices) of the timeout_cycles + 1 consecutive misses
        that ended ``s`` by ERROR REPLY_TIMEOUT (CYC-5: the last one is the boundary after
        the last request); None when the session did not end so."""
        if s.end is None or s.end.reason is not EndReason.ERROR:
            return None
        if not any(e.code is ErrorCode.REPLY_TIMEOUT for e, _ in s.errors):
            return None
        n, lead, tmo = len(s.requests), s.start.reply_lead, s.start.timeout_cycles
        return [i for i in range(n - tmo, n + 1) if i >= lead]

    def _judge_time_out(self, s: Session, tag: str, misses: list[int]) -> None:
        """A clean session the controller ended by its time-out (CYC-5, SES-6), which stops
        the program. When every miss that led to it was this machine's (a stall, the
        suite's reply late), SES-4 and SES-2 are STALLED; when some were the controller's,
        CYC-3 fails on them and the end broke no rule of SES-4 (no ALTOFF ended the
        session), so long as each request before it carried REPLY_MISSED (CYC-4) and the
        report followed (SES-6)."""
        causes = sorted({self._miss_cause(s, i, tag, self.line.byte_s)[0] for i in misses})
        said = f"{tag} ended by REPLY_TIMEOUT after {len(misses)} misses"
        flagged = all(s.requests[i][0].status & Status.REPLY_MISSED for i in misses[:-1])
        if not misses or not flagged or not s.final_report:
            self.problems["alter_end"].append(
                f"{said}, but not every request before it carried REPLY_MISSED (CYC-4) or no "
                "report followed (SES-6)"
            )
            return
        if set(causes) <= set(SUITES_CAUSES):
            s.spoiled = f"{said} this machine caused ({', '.join(causes)})"
            self.excused["alter_end"].append(s.spoiled)
        else:
            s.stopped = f"{said}, not all this machine's ({', '.join(causes)}: see CYC-3)"
            self.noted["alter_end"].append(s.stopped)
        self.stop_reason = f"the program stopped: {s.spoiled or s.stopped}"

    def _judge_end(self, s: Session, tag: str) -> None:
        if s.end is None:
            self.problems["alter_end"].append(f"{tag}: no ALTER_END")
            return
        misses = self._time_out_misses(s)
        if misses is not None:  # the time-out stops the program: later sessions never run
            self._judge_time_out(s, tag, misses)
            return
        last = s.requests[-1][0].cycle if s.requests else None
        if s.end.reason is not EndReason.PROGRAM or s.end.cycle != last or not s.final_report:
            self.problems["alter_end"].append(
                f"{tag}: ALTER_END reason {s.end.reason.name} cycle {s.end.cycle}, report "
                f"{'sent' if s.final_report else 'missing'}; expected PROGRAM, cycle {last}, "
                "a report"
            )
