"""``--role controller``: the verdicts on the sessions the suite served: message order
(SES-2, SES-4, CYC-1), the request grid and first request (TIM-3, TIM-6) and misses by
cause (CYC-3). Times: ``time.monotonic`` seconds, on the line.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from valter.conformance.host_records import Session
from valter.conformance.program import SESSIONS
from valter.conformance.report import Verdict
from valter.conformance.rules import ACK_DELAY_S
from valter.protocol.messages import (
    EndReason,
    Status,
)
from valter.protocol.timing import CONTROLLER_GUARD_S

#: a request may start this much after its boundary (line busy aside): a real controller's
#: clock is punctual, an emulator on a loaded machine is not; 5 ms of the 5.16 ms host
#: deadline at 19200 baud
GRID_TOLERANCE_S = 0.005
BOUNDARY_ERROR_S = GRID_TOLERANCE_S  # how far the reconstructed boundary grid may be off
#: why a clean session's cycle was missed: this machine stalled, the suite's own reply was
#: late (both the suite's), the controller's request reached the line late, an on-time
#: reply counted as missed (both the controller's: they fail CYC-3)
MISS_CAUSES = ("host_stall", "suite_late", "request_late", "controller")
SUITES_CAUSES = ("host_stall", "suite_late")


@dataclass
class _Timing:
    """What the timing verdicts collect over the sessions."""

    first_late: list[str] = field(default_factory=list)
    grid_late: list[str] = field(default_factory=list)
    missed: list[tuple[str, str]] = field(default_factory=list)  # (cause, text)
    latencies: list[float] = field(default_factory=list)  # the suite's own replies, s


class SessionVerdicts:
    """Mixed into :class:`HostRole`; uses its line, station, report and sessions."""

    def _judge_sessions(self) -> None:
        sessions = self.sessions
        if not sessions:
            why = f"no ALTER_START of version 2 within {self.start_wait_s:g} s"
            if self.versions:  # only ALTER_STARTs of another version came (refused, VER-3)
                refused = "; ".join(self.problems["alter_start"])
                self.check("version", "session", False, f"{refused}: {why}")
                why = f"{why} ({refused})"
            else:
                why += ": is program conform running on the controller?"
            self.not_reached = f"no session ran: {why}{self.rate_hint()}"
            return
        timing = _Timing()
        for s in sessions:
            tag = f"session {s.index + 1}"
            self._judge_order(s, tag)
            self._judge_first_cycle(s, tag, timing)
            self._judge_grid(s, tag, timing)
            if s.final_miss is not None:  # a time-out's last miss (host_ends)
                timing.missed.append(s.final_miss)
        self._judge_probes()
        self._judge_timeout()
        self._session_verdicts()
        self._timing_verdicts(timing)

    def _judge_order(self, s: Session, tag: str) -> None:
        """SES-2 (report after ALTER_START), CYC-1 (consecutive cycles), SES-4 (the end)."""
        if s.report is None or s.report.cycle != s.start.first_cycle:
            got = "none" if s.report is None else f"cycle {s.report.cycle}"
            self.problems["alter_start"].append(
                f"{tag}: LOCATION_REPORT after ALTER_START: {got}; expected cycle "
                f"{s.start.first_cycle}"
            )
        for i, (req, _, _) in enumerate(s.requests):
            want = (s.start.first_cycle + i) & 0xFFFF
            if req.cycle != want:
                self.problems["requests"].append(
                    f"{tag}: request {i + 1} has cycle {req.cycle}; expected {want}"
                )
                break
        if s.plan == "clean":
            self._judge_end(s, tag)

    def _judge_first_cycle(self, s: Session, tag: str, timing: _Timing) -> None:
        """TIM-6: the first boundary no earlier than Q + ack_delay + W(ACK)."""
        byte_s = self.line.byte_s
        b0 = s.boundary(0, byte_s)
        if b0 is None or s.report is None:
            return
        earliest = s.t_report + ACK_DELAY_S + 8 * byte_s
        first, read, chain = s.report_times  # the report stamped late by our own stall
        own = self.own_delay(s.t_start - 0.005, first, read, chain)
        if b0 < earliest - BOUNDARY_ERROR_S - own:
            timing.first_late.append(
                f"{tag}: first request's boundary {1e3 * (earliest - b0):.1f} ms before "
                "the start-up messages and the host's ACK could have cleared the line"
            )

    def _judge_grid(self, s: Session, tag: str, timing: _Timing) -> None:
        """TIM-3 (each request at its boundary, the first one never queued), the misses of
        clean sessions by cause, the suite's own reply times."""
        byte_s, lead = self.line.byte_s, s.start.reply_lead
        for i, (req, first, _) in enumerate(s.requests):
            boundary = s.boundary(i, byte_s)
            assert boundary is not None
            # a request may wait for the line (a frame before it), except the first one:
            # the start-up messages must have cleared the line by its boundary
            prev_end = self._line_busy_until(first) if i else boundary
            allowed = max(boundary, prev_end) + byte_s + GRID_TOLERANCE_S
            if first - allowed > self.own_delay(boundary - 0.005, first, *s.reads[i]):
                late_ms = 1e3 * (first - boundary - byte_s)
                text = f"{tag}: request of cycle {req.cycle} started {late_ms:.1f} ms late"
                (timing.grid_late if i else timing.first_late).append(text)
            if i in s.reply_end:
                timing.latencies.append(s.reply_end[i].last - s.requests[i][2])
            if s.plan == "clean" and i >= lead and req.status & Status.REPLY_MISSED:
                timing.missed.append(self._miss_cause(s, i, tag, byte_s))

    def _session_verdicts(self) -> None:
        sessions = self.sessions
        self.check(
            "version",
            "session",
            bool(self.versions) and set(self.versions) == {2},
            f"versions announced: {sorted(set(self.versions))}",
        )
        self._aggregate("alter_start", "session")
        self._aggregate("requests", "session")
        self._aggregate("alter_end", "session")
        clean = [s for s in sessions if s.plan == "clean"]
        complete = [s for s in clean if s.done and s.end and s.end.reason is EndReason.PROGRAM]
        if len(sessions) >= 2:
            gap = sessions[1].t_start - sessions[0].t_end
            ok = sessions[1].done and gap <= 4 * sessions[0].cycle_s + 0.2
            self.check(
                "back_to_back", "session", ok, f"ALTER_START {1e3 * gap:.0f} ms after ALTER_END"
            )
        else:
            why = self.stop_reason or "the program ran fewer than two sessions"
            self.check("back_to_back", "session", None, f"not reached: {why}")
        spoiled = [s for s in clean if s.spoiled]
        cut = [s.spoiled or s.stopped for s in clean if s.spoiled or s.stopped]  # time-outs
        broken = [s for s in clean if s not in complete and not s.spoiled and not s.stopped]
        planned = SESSIONS.count("clean")
        detail = f"{len(complete)} of {planned} clean sessions complete"
        if cut:
            detail += f"; {cut[0]}"
        if len(clean) < planned:
            detail += f"; {planned - len(clean)} never ran"
        ok = True if len(complete) >= planned else False if broken else None
        result = self.check("sessions", "session", ok, detail)
        if result is not None and ok is None and spoiled:
            result.verdict = Verdict.STALLED
        self.check(
            "cycle_wrap",
            "session",
            None,
            "the controller chooses first_cycle; not reached",
            required=False,
        )

    def _timing_verdicts(self, timing: _Timing) -> None:
        self.check(
            "first_request",
            "timing",
            not timing.first_late,
            "; ".join(timing.first_late[:3]) or "every session's first request on its boundary",
        )
        self.check(
            "request_grid",
            "timing",
            not timing.grid_late,
            "; ".join(timing.grid_late[:3])
            or f"{sum(len(s.requests) for s in self.sessions)} requests on the grid",
        )
        missed = timing.missed
        causes = {c: [t for k, t in missed if k == c] for c in MISS_CAUSES}
        blamed = causes["request_late"] + causes["controller"]
        counts = ", ".join(f"{len(v)} {k}" for k, v in causes.items() if v)
        detail = "; ".join(blamed[:3]) or "no cycle missed by the controller's doing"
        if counts:
            detail = f"misses by cause: {counts}; {detail}"
        result = self.check(
            "no_miss",
            "timing",
            not blamed,
            detail,
            misses=len(missed),
            **{f"miss_{k}": len(v) for k, v in causes.items()},
        )
        if result is not None and not blamed and (causes["host_stall"] or causes["suite_late"]):
            result.verdict = Verdict.STALLED
        if timing.latencies:
            ms = np.array(timing.latencies) * 1e3
            self.report.figures["suite_reply_ms"] = {
                "p50": float(np.percentile(ms, 50)),
                "p99": float(np.percentile(ms, 99)),
                "max": float(ms.max()),
            }

    def _line_busy_until(self, t: float) -> float:
        """The end of the last frame from the device that ended before ``t``."""
        lasts = [rx.last for rx in self.peer.log.rx]
        k = bisect.bisect_left(lasts, t)
        return lasts[k - 1] if k else 0.0

    def _miss_cause(self, s: Session, i: int, tag: str, byte_s: float) -> tuple[str, str]:
        """Why boundary ``i`` of a clean session counted a miss (one of
        :data:`MISS_CAUSES`, and a sentence): ``host_stall`` (this machine stalled),
        ``suite_late`` (the suite itself answered late), ``request_late`` (the request the
        reply answered reached the line late: the controller's schedule), ``controller``
        (an on-time reply counted as missed)."""
        j = i - s.start.reply_lead
        req_j, first_j, _ = s.requests[j]
        boundary_j = s.boundary(j, byte_s)
        boundary = s.boundary(i, byte_s)
        assert boundary is not None and boundary_j is not None
        due = boundary - CONTROLLER_GUARD_S
        tx = s.reply_end.get(j)
        end = None if tx is None else tx.last
        cycle = (s.start.first_cycle + i) & 0xFFFF  # request i may not exist (a time-out)
        window = (first_j - s.cycle_s, boundary + s.cycle_s)
        request_late = first_j - (boundary_j + byte_s + GRID_TOLERANCE_S)
        if request_late > self.own_delay(boundary_j - 0.005, first_j, *s.reads[j]):
            late = 1e3 * (first_j - boundary_j - byte_s)
            return "request_late", (
                f"{tag}: cycle {cycle} missed: request {req_j.cycle} reached the line "
                f"{late:.1f} ms after its boundary"
            )
        if self.stalled(*window):
            return "host_stall", f"{tag}: cycle {cycle} missed during a host stall"
        if end is None or end > due:
            return "suite_late", (
                f"{tag}: cycle {cycle} missed: the suite answered late (machine loaded)"
            )
        return "controller", (
            f"{tag}: cycle {cycle} flagged REPLY_MISSED although the reply to cycle "
            f"{req_j.cycle} was on the line {1e3 * (due - end):.1f} ms before it was due"
        )

    def _aggregate(self, name: str, area: str) -> None:
        """One verdict over the problems found; STALLED when the only ones were this
        machine's doing (``excused``); what is ``noted`` (a finding of another check) is
        named in the detail of a pass."""
        problems, excused = self.problems.get(name, []), self.excused.get(name, [])
        noted = self.noted.get(name, [])
        detail = "; ".join((problems or excused or noted)[:3]) or "as specified"
        result = self.check(name, area, not problems, detail)
        if result is not None and not problems and excused:
            result.verdict = Verdict.STALLED
