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
        the program. A time-out of the wrong shape (:meth:`_time_out_wrong`) fails SES-4.
        Else, when every miss that led to it was this machine's (a stall, the suite's reply
        late), SES-4 and SES-2 are STALLED; when some were the controller's, CYC-3 fails on
        them and the end broke no rule of SES-4 (no ALTOFF ended the session). The last
        miss, at the boundary after the last request, has no request to carry it: its cause
        goes to CYC-3 here (``final_miss``)."""
        said = f"{tag} ended by REPLY_TIMEOUT after {len(misses)} misses"
        wrong = self._time_out_wrong(s, misses)
        if wrong:
            self.problems["alter_end"].append(f"{said}, not as CYC-5 says: {wrong}")
            return
        found = [self._miss_cause(s, i, tag, self.line.byte_s) for i in misses]
        causes = sorted({cause for cause, _ in found})
        s.final_miss = found[-1]
        if set(causes) <= set(SUITES_CAUSES):
            s.spoiled = f"{said} this machine caused ({', '.join(causes)})"
            self.excused["alter_end"].append(s.spoiled)
        else:
            s.stopped = f"{said}, not all this machine's ({', '.join(causes)}: see CYC-3)"
            self.noted["alter_end"].append(s.stopped)
        self.stop_reason = f"the program stopped: {s.spoiled or s.stopped}"

    def _time_out_wrong(self, s: Session, misses: list[int]) -> str:
        """What in the time-out that ended ``s`` is not CYC-5's ("" when nothing): not
        timeout_cycles + 1 consecutive misses after the first reply was due, the requests
        before the last one not all flagged REPLY_MISSED (CYC-4), or the one before them
        flagged too (a miss more tolerated), a REPLY_TIMEOUT arg other than
        timeout_cycles + 1, no report after ALTER_END (SES-6), the program going on."""
        n, lead, tmo = len(s.requests), s.start.reply_lead, s.start.timeout_cycles
        flagged = [bool(r.status & Status.REPLY_MISSED) for r, _, _ in s.requests]
        wrong = []
        if len(misses) != tmo + 1:
            wrong.append(f"{len(misses)} boundaries could miss, not {tmo + 1}")
        if not all(flagged[i] for i in misses[:-1]):
            wrong.append("a request before it did not carry REPLY_MISSED")
        if n - tmo - 1 >= lead and flagged[n - tmo - 1]:
            wrong.append(f"request {n - tmo} carried REPLY_MISSED too: {tmo + 1} misses tolerated")
        args = [e.arg for e, _ in s.errors if e.code is ErrorCode.REPLY_TIMEOUT]
        if args != [tmo + 1]:
            wrong.append(f"REPLY_TIMEOUT args {args}, not [{tmo + 1}]")
        if not s.final_report:
            wrong.append("no report after ALTER_END")
        if s is not self.sessions[-1]:
            wrong.append("the program went on")
        return "; ".join(wrong)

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
