"""The controller side of the wire protocol: DDCMP link and ALTER messages <-> Controller.

Sans-I/O like the codec it drives: the process feeds received bytes (:meth:`on_bytes`),
ticks the link timers, runs one controller cycle per :meth:`run_cycle` and writes what
``link.data_to_send()`` returns. Everything follows protocols/val2-alter.md:

- ``ALTON`` (external) -> ALTER_START (first_cycle from the line model once the start-up
  messages and the host's ACK have cleared the line, TIM-6; reply lead L from
  :func:`valter.protocol.timing.budget`; total limits reachable in non-cumulative mode,
  LIM-4), then LOCATION_REPORT (cycle = first_cycle);
- every cycle j >= first_cycle: the reply echoing j - L is handed to
  :meth:`Controller.step` (cycles before first_cycle + L have no reply due and take zero
  data); a reply that has not arrived is ``MISSING``; then the ground truth of cycle j is
  published (``on_cycle``) and CYCLE_REQUEST j goes out with the controller's status and
  the next ``feedback_joints`` actual joint angles, round-robin (MSG-8);
- replies: judged by :class:`valter.protocol.alter_session.AlterSession` (CYC-6: wrong
  cycle -> ERROR BAD_CYCLE, duplicate, late, on time), with the arrival time of their last
  byte by the line model when ``receive_baud`` is set (TIM-10: the emulator paces what it
  receives as well as what it sends);
- an error that ends ALTER: ERROR (REPLY_TIMEOUT carries the consecutive misses), then
  ALTER_END, then LOCATION_REPORT; ALTOFF or program end: ALTER_END PROGRAM; host
  ALTER_END: the controller ends ALTER (HOST_REQUEST) at the next boundary; E-stop, ABORT
  and shutdown: ALTER_END ABORT (SES-4..SES-8);
- LOCATION_QUERY: a LOCATION_REPORT at once, or during ALTER right after the next
  CYCLE_REQUEST (SES-13); a malformed or controller-only message: ERROR PROTOCOL;
  ALTER_DATA or ALTER_END without ALTER: ERROR NOT_ACTIVE, except replies in flight for
  unanswered requests of the session that ended last (CYC-7, counted as late); ERROR
  VERSION from the host ends ALTER (VER-4);
- a link restart ends nothing by itself: the replies stop and the timeout rule stops the
  arm (SES-10). Messages that cannot be sent while the link is down are counted.

Cycle numbers are the controller's (1 for its first cycle); :class:`Cycles` makes the
16-bit wire field and the 8-bit echo. Units as in the messages: mm and degrees, WORLD for
locations.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from emulator.controller import (
    AlterEnded,
    AlterStarted,
    Controller,
    ControllerError,
    CycleResult,
    ProgramEnded,
    Typed,
)
from emulator.offset import MISSING, ZERO, AlterIncrement
from emulator.session_bounds import AlterBounds
from emulator.session_input import HostInput, SessionCounters
from emulator.session_line import LineAccess
from valter.protocol import (
    CycleRequest,
    EndReason,
    Error,
    ErrorCode,
    Link,
    LinkRestarted,
    LinkUp,
    MessageReceived,
)
from valter.protocol.alter_session import AlterSession, Cycles
from valter.protocol.arrivals import LockstepArrivals, ReceiveTimes
from valter.protocol.link import FrameRejected


class ControllerSession(HostInput, AlterBounds, LineAccess):
    """Binds one :class:`Controller` to one DDCMP :class:`Link` (see the module docstring).

    ``reply_lead`` L and ``feedback_joints`` n are announced in ALTER_START;
    ``on_cycle(result)`` runs after each controller cycle, before its CYCLE_REQUEST is
    sent (the ground truth of cycle j goes out before request j); ``autostart`` names a
    program executed when the link first comes up. :attr:`events` collects the notable
    events as JSON-ready dicts for the process to drain. The host's messages are taken by
    :class:`~emulator.session_input.HostInput`, ALTER_START and ALTER_END written by
    :class:`~emulator.session_bounds.AlterBounds`, the line driven through
    :class:`~emulator.session_line.LineAccess`.
    """

    def __init__(
        self,
        controller: Controller,
        link: Link,
        *,
        reply_lead: int,
        feedback_joints: int = 2,
        on_cycle: Callable[[CycleResult], None] | None = None,
        autostart: str | None = None,
        receive_baud: int | None = None,
        lockstep: bool = False,
    ) -> None:
        self.controller = controller
        self.link = link
        self.reply_lead = reply_lead
        self.feedback_joints = feedback_joints
        self.on_cycle = on_cycle
        self.autostart = autostart
        self.alter: AlterSession | None = None
        self.counters = SessionCounters()
        self.events: list[dict[str, Any]] = []
        #: how late (s) the process started the cycle being run (wall clock; 0 in lockstep)
        self.started_late_s = 0.0
        self._ended: AlterSession | None = None  # the last session, for replies in flight
        self._read, self._arrival = _arrival_model(receive_baud, lockstep, link)
        self.lockstep = lockstep
        self._after_request: list[bytes] = []
        self._feedback_index = 0
        self._recovery_at_start = 0  # the link's recoveries (VER-5) when ALTER started

    # --- events --------------------------------------------------------------------------

    def emit(self, event: str, /, **fields: Any) -> None:
        """Record a notable event; ``cycle`` is the last cycle the controller ran."""
        self.events.append({"event": event, "cycle": self.controller.cycle, **fields})

    # --- input ---------------------------------------------------------------------------

    def on_bytes(self, data: bytes, now: float) -> None:
        """Feed bytes read from the serial line (read at ``now``)."""
        self._read(len(data), now)
        for event in self.link.receive(data, now):
            if type(event) is MessageReceived:
                self._on_message(event.payload, now, self._arrival(event, now))
            elif isinstance(event, LinkUp):
                self.counters.link_ups += 1
                self.emit("link_up")
                if self.autostart is not None:
                    name, self.autostart = self.autostart, None
                    self._execute(name)
            elif isinstance(event, LinkRestarted):
                self.counters.link_restarts += 1
                self.emit("link_restarted", lost=event.lost)
            elif isinstance(event, FrameRejected):
                pass  # counted by the link (link.counters.rejected)

    def _execute(self, name: str) -> None:
        try:
            self.controller.execute(name)
        except ValueError as exc:
            self.emit("error", code=None, name=None, arg=0, message=str(exc))

    # --- the cycle -----------------------------------------------------------------------

    def reply_ready(self) -> bool:
        """Lockstep (CYC-10): may the next boundary run? Once the reply to every request sent
        has arrived (on time or late), and, before the first request, once the host has
        acknowledged the start-up messages (TIM-6: in virtual time the host's ACK must not
        land on the first reply)."""
        alter = self.alter
        if alter is None:
            return True
        boundary = self.controller.cycle + 1
        if boundary == alter.first and self.link.outstanding:
            return False
        return alter.ready(boundary)

    def run_cycle(self, now: float) -> CycleResult:
        """Run one controller cycle and send what it produced (see the module docstring)."""
        controller = self.controller
        cycle = controller.cycle + 1
        alter = self.alter
        external: AlterIncrement | object | None = None
        if alter is not None:
            alter.anchor(cycle, now - self.started_late_s)
            reply, missed = alter.take(cycle)
            if reply is not None:
                external = AlterIncrement(*reply.vector)
            elif missed is None:
                external = ZERO
            else:
                external = MISSING
                self.counters.misses += 1
                self.emit(
                    "reply_missed",
                    request=missed.request,
                    consecutive=missed.consecutive,
                    started_late_ms=round(1e3 * self.started_late_s, 3),
                )
        result = controller.step(external)  # type: ignore[arg-type]
        if result.events:
            self._on_events(result, now)
        if self.on_cycle is not None:
            self.on_cycle(result)
        alter = self.alter
        if alter is not None and cycle >= alter.first:
            self._request(result, alter, now)
        return result

    def _request(self, result: CycleResult, alter: AlterSession, now: float) -> None:
        n = self.feedback_joints
        first = self._feedback_index
        actual = result.actual
        joints = tuple(actual[(first + i) % 6] for i in range(n))
        self._feedback_index = (first + n) % 6
        request = CycleRequest(Cycles.wire(result.cycle), result.status, first, joints)
        self._send(request.encode(), now)
        alter.requested(result.cycle)
        self.counters.requests += 1
        if self._after_request:
            for payload in self._after_request:
                self._send(payload, now)
            self._after_request.clear()
        # LNK-11: an ACK falling due just before the next request waits to ride in it
        self.link.data_due = alter.boundary_s(result.cycle + 1)

    def _on_events(self, result: CycleResult, now: float) -> None:
        cycle = result.cycle
        error: ControllerError | None = None
        for event in result.events:
            if isinstance(event, AlterStarted):
                if not event.internal:
                    self._start_alter(event, cycle, now)
                first = cycle + 1 if self.alter is None else self.alter.first
                self.emit(
                    "alter_start",
                    internal=event.internal,
                    mode=int(event.mode),
                    first_cycle=first,
                    reply_lead=self.reply_lead,
                )
            elif isinstance(event, ControllerError):
                error = event
                arg = event.arg
                self.emit(
                    "error",
                    code=None if event.code is None else int(event.code),
                    name=None if event.code is None else event.code.name,
                    arg=arg,
                    message=event.message,
                )
                if self.alter is not None and event.code not in (None, ErrorCode.HOST_FAULT):
                    self._send(Error(Cycles.wire(cycle), event.code, arg).encode(), now)
            elif isinstance(event, AlterEnded):
                reason = event.reason
                if error is not None and error.code is ErrorCode.ESTOP:
                    reason = EndReason.ABORT  # SES-8: E-stop ends ALTER as ABORT
                self._end_alter(reason, cycle, now)
            elif isinstance(event, ProgramEnded):
                self.emit("program_end", name=event.name, reason=event.reason)
            elif isinstance(event, Typed):
                self.emit("typed", text=event.text)

    def shutdown(self) -> None:
        """Stop the arm and end ALTER (reason ABORT) at the next cycle: SIGINT/SIGTERM."""
        self.controller.abort()


def _arrival_model(
    baud: int | None, lockstep: bool, link: Link
) -> tuple[Callable[[int, float], None], Callable[[MessageReceived, float], float]]:
    """How the session times what it reads (TIM-10), chosen once: ``read(n, now)`` for
    each read of ``n`` bytes and ``arrival(message, now)``, the time (s) the message's last
    byte reached the controller. No line model (``baud`` None): when it was read; wall
    clock: every byte stretched to line speed from when it was read
    (:class:`ReceiveTimes`); lockstep: data messages only, after the controller's latest
    one (:class:`LockstepArrivals`)."""
    if baud is None:
        return _ignore, lambda _message, now: now
    if lockstep:
        data = LockstepArrivals(baud)
        return _ignore, lambda m, now: data.arrival(len(m.payload), now, link.data_cleared)
    times = ReceiveTimes(baud)
    return times.feed, lambda m, now: max(now, times.arrival(m.end))


def _ignore(_nbytes: int, _now: float) -> None:
    """Lockstep and no line model: a read moves no arrival time."""
