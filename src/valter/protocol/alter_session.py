"""The ALTER session machine, one for both roles (protocols/val2-alter.md sections 6-8).

As h11's ``_state.py`` writes its rules once and never asks which side it plays, this module
holds every rule about cycles and replies, for the controller (emulator/session.py) and the
host (gateway/session.py) alike, so they cannot disagree:

- :class:`Cycles`: cycle arithmetic (CYC-1), the only place that knows the 16-bit cycle
  wrap and the 8-bit echo;
- :class:`AlterSession`: one session's parameters from ALTER_START, its boundary times and
  reply deadlines (TIM-4, CYC-3), the requests made, the verdict on every reply (CYC-6:
  wrong cycle, duplicate, late, on time), the replies kept for their boundary and the
  misses (CYC-2, CYC-4, CYC-5);
- :func:`judge_after_end`: a reply while no session is active (CYC-7: in flight or
  NOT_ACTIVE).

The controller calls :meth:`AlterSession.requested` when it sends a request,
:meth:`AlterSession.judge` for every ALTER_DATA (with its arrival time, TIM-10) and
:meth:`AlterSession.take` at each boundary; the host calls :meth:`AlterSession.requested`
for every request it receives and :meth:`AlterSession.judge` with the time its reply will
have arrived, to know before the controller does whether the reply is on time. Cycle
numbers here are full integers (never wrapped); times are seconds on the caller's clock.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from enum import Enum

from valter.protocol.messages import AlterData, AlterStart
from valter.protocol.timing import CONTROLLER_GUARD_S

#: the names the package :mod:`valter.protocol` re-exports
__all__ = ["AlterSession", "Cycles", "Judged", "Missed", "Verdict"]

ANSWERED_KEPT = 256  # requests whose verdict is remembered (duplicates within this window)


class Cycles:
    """Cycle arithmetic (CYC-1): 16-bit cycle numbers on the wire, the echo their low 8 bits,
    and full (unwrapped) integers everywhere else."""

    WIRE = 1 << 16
    ECHO = 1 << 8
    HALF_ECHO = ECHO // 2

    @classmethod
    def wire(cls, cycle: int) -> int:
        """The 16-bit cycle field of ``cycle``."""
        return cycle % cls.WIRE

    @classmethod
    def echo(cls, cycle: int) -> int:
        """ALTER_DATA's echo of request ``cycle``."""
        return cycle % cls.ECHO

    @classmethod
    def back(cls, latest: int, echo: int) -> int:
        """How many requests back from ``latest`` the echo names (0..255)."""
        return (latest - echo) % cls.ECHO

    @classmethod
    def unwrap(cls, wire: int, near: int) -> int:
        """The full cycle number whose 16-bit field is ``wire``, closest to ``near``."""
        ahead = (wire - near) % cls.WIRE
        return near + ahead - (cls.WIRE if ahead >= cls.WIRE // 2 else 0)

    @classmethod
    def named(cls, latest: int, echo: int) -> int | None:
        """The request the echo names, counting back from ``latest`` (None: ahead of it)."""
        back = cls.back(latest, echo)
        return None if back >= cls.HALF_ECHO else latest - back


class Verdict(Enum):
    """What a reply is (CYC-6, CYC-7, CYC-8)."""

    ON_TIME = "on_time"
    LATE = "late"
    DUPLICATE = "duplicate"
    WRONG_CYCLE = "wrong_cycle"
    IN_FLIGHT = "in_flight"  # after the session ended, for a request without a reply: late
    AFTER_END = "after_end"  # after the host's ALTER_END: discarded without error
    NOT_ACTIVE = "not_active"


@dataclass(frozen=True, slots=True)
class Judged:
    """The verdict on one reply: ``request`` is the full cycle it names (None if none)."""

    verdict: Verdict
    echo: int
    request: int | None
    arrival_s: float


@dataclass(frozen=True, slots=True)
class Missed:
    """Boundary ``cycle`` had a reply due (to ``request``) that was not on time (CYC-4);
    ``consecutive`` misses so far; ``timed_out`` when that exceeds the tolerance (CYC-5)."""

    cycle: int
    request: int
    consecutive: int
    timed_out: bool


@dataclass(slots=True)
class SessionCounts:
    requests: int = 0
    on_time: int = 0
    misses: int = 0
    late: int = 0
    duplicate: int = 0
    wrong_cycle: int = 0


@dataclass
class AlterSession:
    """One ALTER session (ALTER_START to ALTER_END) as both roles see it.

    ``first`` is the full number of the first request; ``origin_s`` the time of boundary
    ``first`` on the caller's clock (the controller knows it; the host sets it from the
    first request with :meth:`anchor`)."""

    start: AlterStart
    first: int
    origin_s: float | None = None
    latest: int | None = None
    ending: bool = False  # the host asked to end: no reply is due any more (SES-5)
    counts: SessionCounts = field(default_factory=SessionCounts)
    consecutive: int = 0
    _answered: OrderedDict[int, Verdict] = field(default_factory=OrderedDict)
    _kept: dict[int, AlterData] = field(default_factory=dict)
    _taken: int = field(default=-(1 << 62), repr=False)  # the last boundary take() handled
    #: the session that ended last: its replies may still be in flight (CYC-6, CYC-7)
    previous: AlterSession | None = field(default=None, repr=False)

    # --- time ------------------------------------------------------------------------
    @property
    def cycle_s(self) -> float:
        return self.start.cycle_us / 1e6

    @property
    def lead(self) -> int:
        return self.start.reply_lead

    def anchor(self, cycle: int, boundary_s: float) -> None:
        """Boundary ``cycle`` is at ``boundary_s``: (re)sets the origin of the boundary times
        (the controller at every boundary, so a clock re-anchored after a pause is followed;
        the host at its first request)."""
        self.origin_s = boundary_s - (cycle - self.first) * self.cycle_s

    def boundary_s(self, cycle: int) -> float:
        """The time of boundary ``cycle`` (T_j)."""
        if self.origin_s is None:
            raise RuntimeError("boundary times unknown before the first request")
        return self.origin_s + (cycle - self.first) * self.cycle_s

    def deadline_s(self, request: int) -> float:
        """The latest arrival of the last byte of the reply to ``request`` (CYC-3)."""
        return self.boundary_s(request + self.lead) - CONTROLLER_GUARD_S

    # --- requests --------------------------------------------------------------------
    def requested(self, cycle: int) -> None:
        """Request ``cycle`` was sent (controller) or received (host)."""
        self.latest = cycle
        self.counts.requests += 1

    def full_cycle(self, wire: int) -> int:
        """The full number of a request's 16-bit cycle field (host side)."""
        return Cycles.unwrap(wire, self.first if self.latest is None else self.latest)

    def names(self, echo: int) -> int | None:
        """The request of this session the echo names (CYC-1), or None."""
        if self.latest is None:
            return None
        request = Cycles.named(self.latest, echo)
        return request if request is not None and request >= self.first else None

    def answered(self, request: int) -> bool:
        return request in self._answered

    # --- replies ---------------------------------------------------------------------
    def judge(self, reply: AlterData, arrival_s: float, *, keep: bool = True) -> Judged:
        """The verdict on ``reply`` whose last byte arrived at ``arrival_s`` (CYC-6); an
        on-time reply is kept for its boundary (:meth:`take`) unless ``keep`` is False (the
        host, which only predicts the controller's verdict)."""
        request = self.names(reply.cycle)
        if request is None:
            previous = self.previous
            old = previous.names(reply.cycle) if previous is not None else None
            if old is not None and not previous.answered(old):  # type: ignore[union-attr]
                return judge_after_end(previous, reply, arrival_s)  # in flight (CYC-7)
            # CYC-6 rule 1: naming an answered request of the last session is a wrong
            # cycle too; "duplicate" is CYC-7's verdict, while no session is active
            self.counts.wrong_cycle += 1
            return Judged(Verdict.WRONG_CYCLE, reply.cycle, None, arrival_s)
        if request in self._answered:
            self.counts.duplicate += 1
            return Judged(Verdict.DUPLICATE, reply.cycle, request, arrival_s)
        if self.ending:
            verdict = Verdict.AFTER_END
        elif arrival_s > self.deadline_s(request) or request + self.lead <= self._taken:
            verdict = Verdict.LATE
            self.counts.late += 1
        else:
            verdict = Verdict.ON_TIME
            self.counts.on_time += 1
            if keep:
                self._kept[request] = reply
        self._remember(request, verdict)
        return Judged(verdict, reply.cycle, request, arrival_s)

    def _remember(self, request: int, verdict: Verdict) -> None:
        self._answered[request] = verdict
        while len(self._answered) > ANSWERED_KEPT:
            self._answered.popitem(last=False)

    def due(self, boundary: int) -> int | None:
        """The request whose reply boundary ``boundary`` applies (CYC-2), or None."""
        request = boundary - self.lead
        return request if request >= self.first and not self.ending else None

    def ready(self, boundary: int) -> bool:
        """Lockstep (CYC-10): may boundary ``boundary`` run? Once every request sent has
        had its reply judged (on time or late), so that in virtual time the host answers
        each request at once, whatever the reply lead; or when no reply is due any more."""
        if self.ending or self.latest is None or boundary <= self.latest:
            return True
        return self.latest in self._answered

    def take(self, boundary: int) -> tuple[AlterData | None, Missed | None]:
        """Boundary ``boundary`` runs: the reply to apply (None: none due, or a miss) and the
        miss, if it is one (CYC-2, CYC-4, CYC-5)."""
        self._taken = boundary
        request = self.due(boundary)
        if request is None:
            return None, None
        reply = self._kept.pop(request, None)
        for old in [k for k in self._kept if k < request]:
            del self._kept[old]
        if reply is not None:
            self.consecutive = 0
            return reply, None
        self.counts.misses += 1
        self.consecutive += 1
        timed_out = self.consecutive > self.start.timeout_cycles
        return None, Missed(boundary, request, self.consecutive, timed_out)


def judge_after_end(ended: AlterSession | None, reply: AlterData, arrival_s: float) -> Judged:
    """A reply while no session is active (CYC-7): in flight for a request of the session
    that ended last and had no reply, a duplicate, or NOT_ACTIVE."""
    if ended is None or (request := ended.names(reply.cycle)) is None:
        return Judged(Verdict.NOT_ACTIVE, reply.cycle, None, arrival_s)
    if ended.answered(request):
        ended.counts.duplicate += 1
        return Judged(Verdict.DUPLICATE, reply.cycle, request, arrival_s)
    ended._remember(request, Verdict.IN_FLIGHT)
    ended.counts.late += 1
    return Judged(Verdict.IN_FLIGHT, reply.cycle, request, arrival_s)
