"""``--role host``: the controller's view of the host's replies (response times from the
request's last byte to the reply's first and last byte, misses by cause: host stall,
controller late, host) and the verdicts on the clean sessions (TIM-4, CYC-9, LIM-5,
SES-2, CYC-1). Times: ``time.monotonic`` seconds, on the line."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from valter.conformance.controller_records import Session
from valter.conformance.report import Verdict
from valter.protocol.timing import CONTROLLER_GUARD_S
from valter.response_attribution import LOOKBACK_S, REQUEST_SLACK_S, late_run_starts


@dataclass
class Observed:
    """What :meth:`ControllerVerdicts.observe` collects."""

    first_ms: list[float] = field(default_factory=list)
    last_ms: list[float] = field(default_factory=list)
    causes: dict[str, list[str]] = field(
        default_factory=lambda: {"host_stall": [], "controller_late": [], "host": []}
    )
    limits: list[str] = field(default_factory=list)
    twice: list[str] = field(default_factory=list)

    def figures(self, cycles: int, b) -> dict:
        return {
            "cycles": cycles,
            "reply_first_ms": _percentiles(self.first_ms),
            "reply_last_ms": _percentiles(self.last_ms),
            "misses": {k: len(v) for k, v in self.causes.items()},
            "host_deadline_ms": 1e3 * b.host_deadline_s,
            "reply_lead": b.reply_lead,
        }


class ControllerVerdicts:
    """Mixed into :class:`~valter.conformance.as_controller.ControllerRole`."""

    def observe(self, sessions: list[Session]) -> Observed:
        """The controller's view of the replies in ``sessions``: response times (request's
        last byte to the reply's first and last byte, ms), misses by cause (``host_stall``:
        this machine stalled; ``controller_late``: the suite's own request went out late;
        ``host``: the host under test), limit excursions and double replies."""
        with self.stalls_indexed():
            return self._observe(sessions)

    def _observe(self, sessions: list[Session]) -> Observed:
        lead, guard, t = self.budget.reply_lead, CONTROLLER_GUARD_S, self.cycle_s
        seen = Observed()
        first_ms, last_ms, causes = seen.first_ms, seen.last_ms, seen.causes
        limits, twice = seen.limits, seen.twice
        b = self.budget
        for s in sessions:
            total = np.zeros(6)
            lates = [c.request_late_s(b.request_wire_s) for c in s.cycles]
            starts = late_run_starts([c.boundary for c in s.cycles], lates)
            for c, request_late_s, run_start in zip(s.cycles, lates, starts, strict=True):
                due = c.boundary + lead * t - guard
                ok = [r for r in c.replies if r[2] <= due]
                for msg, first, last in c.replies:
                    first_ms.append(1e3 * (first - c.req_last))
                    last_ms.append(1e3 * (last - c.req_last))
                    vec = np.array(msg.vector)
                    total += vec
                    if (np.abs(vec[:3]) > s.start.step_limit_mm + 1e-9).any() or (
                        np.abs(vec[3:]) > s.start.step_limit_deg + 1e-9
                    ).any():
                        limits.append(f"cycle {c.cycle}: increment {msg.vector}")
                    if (np.abs(total[:3]) > s.start.total_limit_mm + 1e-9).any() or (
                        np.abs(total[3:]) > s.start.total_limit_deg + 1e-9
                    ).any():
                        limits.append(f"cycle {c.cycle}: total offset {tuple(total)}")
                if len(c.replies) > 1:
                    twice.append(f"cycle {c.cycle}: {len(c.replies)} replies")
                if ok:
                    continue
                # lateness past the due time (a missing reply: a whole cycle at least)
                late_s = c.replies[0][2] - due if c.replies else t
                # from the first late request of the run: a request queued behind the
                # suite's earlier late frames is late because they were
                stalled_s = self.stall_time(run_start - LOOKBACK_S, due + late_s)
                if stalled_s >= late_s:
                    causes["host_stall"].append(f"cycle {c.cycle}")
                elif request_late_s - min(request_late_s, stalled_s) > REQUEST_SLACK_S:
                    causes["controller_late"].append(f"cycle {c.cycle}")
                else:
                    late = (
                        f"{1e3 * (c.replies[0][2] - due):.1f} ms late (first byte "
                        f"{1e3 * (c.replies[0][1] - c.req_last):.1f} ms after the request)"
                        if c.replies
                        else "no reply"
                    )
                    causes["host"].append(f"cycle {c.cycle}: {late}")
        return seen

    def _judge_clean(self) -> None:
        b = self.budget
        clean = [s for s in self.sessions if not s.probe]
        seen = self.observe(clean)
        causes, limits, twice = seen.causes, seen.limits, seen.twice
        echo_bad: list[str] = []
        for text, _ in self.stray:
            echo_bad.append(text)
        n = sum(len(s.cycles) for s in clean)
        misses = {k: len(v) for k, v in causes.items()}
        self.report.figures["controller_observed"] = seen.figures(n, b)
        detail = f"{n} cycles; misses: {misses}"
        if causes["host"]:
            detail += "; " + ", ".join(causes["host"][:3])
        result = self.check(
            "reply_deadline",
            "timing",
            not causes["host"] and not causes["controller_late"],
            detail,
            **{f"miss_{k}": v for k, v in misses.items()},
        )
        if result is not None and not causes["host"] and causes["controller_late"]:
            result.verdict = Verdict.STALLED  # the suite itself could not keep the grid
            result.detail = "the suite's own requests were late (machine loaded); " + detail
        elif result is not None and causes["host_stall"] and result.verdict is Verdict.PASS:
            result.verdict = Verdict.STALLED
            result.detail = "host stalled during some cycles; " + detail
        self.check(
            "echo",
            "session",
            not echo_bad,
            "; ".join(echo_bad[:3]) or "every reply echoes a cycle requested",
        )
        self.check(
            "reply_once", "session", not twice, "; ".join(twice[:3]) or "one reply per request"
        )
        self.check(
            "host_limits",
            "session",
            not limits,
            "; ".join(limits[:3]) or "within the announced limits",
        )
        ended = [
            f"session {s.index + 1}: the host ended it with ALTER_END (cycle {s.host_end[0]}) "
            f"after {len(s.cycles)} of {self.cycles} requests"
            for s in clean
            if s.host_end is not None
        ]
        whole = [s for s in clean if s.host_end is None and len(s.cycles) == self.cycles]
        self.check(
            "host_sessions",
            "session",
            len(whole) == 5,
            f"{len(whole)} of 5 sessions of {self.cycles} cycles answered to the end, back to "
            "back"
            + (
                f"; {'; '.join(ended[:3])}: a host under test must answer every request of "
                "the session (SES-3, CYC-9), not end it (give it what it needs to answer)"
                if ended
                else ""
            ),
        )
        wraps = [c for s in clean for c in s.cycles if c.cycle in (0, 255, 65535)]
        answered = all(c.replies for c in wraps)
        self.check(
            "cycle_wrap",
            "session",
            answered and len(wraps) >= 3,
            f"{len(wraps)} cycles at a wrap, all answered: {answered}",
            window=(clean[0].cycles[0].boundary, clean[-1].t_end) if clean else None,
        )
        log = self.peer.log
        wrapped = log.crossed_wrap
        self.check(
            "seq_wrap",
            "link",
            wrapped or None,
            f"{len(log.delivered_nums)} messages received",
            required=False,
        )


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "p999": None, "max": None}
    a = np.array(values)
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "p999": float(np.percentile(a, 99.9)),
        "max": float(a.max()),
    }
