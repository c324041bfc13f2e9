"""``--role host``: the suite plays the controller against a host under test.

Five back-to-back sessions of ``cycles`` requests each on the cycle grid (the second
starts with the cycle after 250 so the echo wraps, the fourth at 65530 so the 16-bit cycle
wraps), then a probe session (a corrupted request, a NAKed reply, a lost request and
REP, a REP with nothing lost, a duplicated request, the host's REP timer, an ending
ERROR), then a link restart and a short session. Each reply is judged as the controller
sees it: on the line, its last byte before the boundary it is applied at less the
controller's guard (protocols/val2-alter.md, timing rules). Times: ``time.monotonic``
seconds, on the line.
"""

from __future__ import annotations

import numpy as np

from valter.conformance.controller_probes import PROBE_CYCLES, PROBE_SESSION, ControllerProbes
from valter.conformance.controller_records import Cycle, Session
from valter.conformance.controller_verdicts import ControllerVerdicts
from valter.conformance.rules import ACK_DELAY_S
from valter.conformance.suite import Received, Suite
from valter.protocol import messages
from valter.protocol.timing import budget

#: the pose the suite reports (READY of valter-emulator: tool point in WORLD, mm and deg)
READY_LOCATION = (596.303, -150.05, 657.446, 90.0, 0.0, 0.0)
READY_JOINTS = (0.0, 45.0, -180.0, 0.0, 45.0, 0.0)
FIRST_CYCLES = (0, None, 250, 65530, None)  # None: continue from the previous session


class ControllerRole(ControllerVerdicts, ControllerProbes, Suite):
    role = "host"
    startup_s = 10.0

    def __init__(self, *args, cycles: int = 56, cycle_s: float = 0.028, **kw) -> None:
        super().__init__(*args, **kw)
        self.cycles = cycles
        self.cycle_s = cycle_s
        self.budget = budget(self.line.baud if self.line.byte_s else 10**7, cycle_s=cycle_s)
        self.peer.ack_delay = self.budget.ack_delay_s  # TIM-7, TIM-8: the rate's timers
        self.peer.rep_timeout = self.budget.rep_timeout_s
        self.sessions: list[Session] = []
        self.session: Session | None = None
        self.by_echo: dict[int, Cycle] = {}
        self.stray: list[tuple[str, float]] = []  # replies and messages outside any session
        self.outside: list[Received] = []
        self.on_message = self._on_message
        self.next_cycle = 0

    # --- the run (after the link's start-up: Suite.run) ----------------------------------

    def _run(self) -> None:
        self.run_for(0.2)
        for i, first in enumerate(FIRST_CYCLES):
            self._session(i, first, self.cycles)
        self.dups_before_probes = len(self.peer.log.duplicates)
        self._judge_clean()
        if self.wants("session"):
            self._version_probe()
        if self.wants("link") or self.wants("session"):
            while len(self.sessions) < PROBE_SESSION:
                self._session(len(self.sessions), None, 4)  # (only without the probe)
            self._session(PROBE_SESSION, None, PROBE_CYCLES, probe=True)
        self._restart()

    def _wait_until(self, t: float) -> None:
        while (left := t - self.line.now()) > 0:
            self.pump(left)

    def _session(
        self, index: int, first: int | None, count: int, probe: bool = False, version1=False
    ) -> None:
        first = self.next_cycle if first is None else first
        b = self.budget
        start = messages.AlterStart(
            messages.AlterMode.CUMULATIVE | messages.AlterMode.WORLD,
            cycle_us=round(self.cycle_s * 1e6),
            reply_lead=b.reply_lead,
            timeout_cycles=b.default_timeout_cycles,  # TIM-9
            first_cycle=first,
        )
        s = Session(index, start, probe=probe or version1)
        now = self.line.now()
        if version1:  # the version-1 layout: 17 bytes, no version byte
            self.peer.send(start.encode()[:17])
        else:
            self.send(start)
        cleared = self.send(self._report(first)).planned
        self.sessions.append(s)
        self.session = s
        # TIM-6: the first boundary after the start-up messages and the host's ACK of them
        # (after ack_delay, if no reply carried it) can have cleared the line
        t = self.cycle_s
        clear = cleared + ACK_DELAY_S + 8 * self.line.byte_s
        boundary = now + max(t, np.ceil((clear - now) / t) * t)
        for i in range(count):
            cycle = (first + i) & 0xFFFF
            self.peer.data_due = boundary
            self._wait_until(boundary)
            if s.host_end is not None:
                break
            self._request(s, cycle, boundary, i)
            boundary += t
        self._wait_until(boundary)
        last = (first + len(s.cycles) - 1) & 0xFFFF
        if s.host_end is not None:  # SES-5: at the next boundary, ALTER_END HOST_REQUEST
            self.peer.hold_acks = False
            self.send(messages.AlterEnd(last, messages.EndReason.HOST_REQUEST))
            self.send(self._report(last))
            if probe:
                self.not_reached = (
                    f"the host ended the probe session with ALTER_END at cycle {s.host_end[0]}"
                )
        elif probe:
            self._probe_tail(s, last, boundary)
        else:
            self.send(messages.AlterEnd(last, messages.EndReason.PROGRAM))
            self.send(self._report(last))
        s.t_end = self.line.now()
        self.session = None
        self.next_cycle = (last + 1) & 0xFFFF

    def _status(self, s: Session) -> messages.Status:
        lead = s.start.reply_lead
        if len(s.cycles) < lead:
            return messages.Status.MOVING
        due = s.cycles[-lead]
        on_time = [r for r in due.replies if r[2] <= due.boundary + lead * self.cycle_s]
        moving = messages.Status.MOVING
        return moving if on_time else moving | messages.Status.REPLY_MISSED

    def _request(self, s: Session, cycle: int, boundary: float, i: int) -> None:
        first_joint = (2 * len(s.cycles)) % 6
        joints = tuple(READY_JOINTS[(first_joint + k) % 6] for k in range(2))
        req = messages.CycleRequest(cycle, self._status(s), first_joint, joints)
        c = Cycle(cycle, boundary)
        s.cycles.append(c)
        self.by_echo[cycle & 0xFF] = c
        if s.probe and s.index == PROBE_SESSION:
            c.req = self._probe_request(s, i, req, c)
        else:
            c.req = self.send(req)

    def _report(self, cycle: int) -> messages.LocationReport:
        return messages.LocationReport(cycle, *READY_LOCATION, READY_JOINTS)  # type: ignore[arg-type]

    def _on_message(self, rec: Received) -> None:
        msg = rec.message
        if isinstance(msg, messages.AlterData):
            c = self.by_echo.get(msg.cycle) if self.session is not None else None
            if c is None:
                self.stray.append((f"ALTER_DATA echo {msg.cycle}", rec.last))
            else:
                c.replies.append((msg, rec.first, rec.last))
        elif msg is None and rec.payload[:1] == b"\x11":
            self.stray.append((f"undecodable ALTER_DATA: {rec.error}", rec.last))
        elif isinstance(msg, messages.AlterEnd) and self.session is not None:
            if self.session.host_end is None:
                self.session.host_end = (msg.cycle, rec.last)
        else:
            self.outside.append(rec)

    # --- judging the clean sessions ------------------------------------------------------

    def measure(self, cycles: int) -> dict:
        """Benchmarks: start the link, run one session of ``cycles`` requests, end it;
        returns the controller-observed figures (see :meth:`observe`), over the requests
        sent (``host_ended_at``: the cycle of the host's ALTER_END if it ended the session
        early, SES-5)."""
        with self.stalls:
            if not self.startup(30.0):
                raise RuntimeError("the host under test did not start the link")
            self.run_for(0.2)
            self._session(0, 0, cycles)
            self.run_for(0.2)
        seen = self.observe(self.sessions)
        s = self.sessions[0]
        figures = seen.figures(len(s.cycles), self.budget)  # fewer when the host ended it
        figures["host_ended_at"] = None if s.host_end is None else s.host_end[0]
        figures["host_stalls"] = self.stalls.summary().count
        return figures

    # --- the probe session ---------------------------------------------------------------
