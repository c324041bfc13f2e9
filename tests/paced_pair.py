"""A controller session and a host on a simulated paced line, in virtual time.

Written from the spec's line model (TIM-1) alone: each direction carries 10 bits per byte
at ``baud``; bytes a side writes arrive at the other side when their last byte would have
crossed the line, and are handed to it then. The host answers each CYCLE_REQUEST
``host_s`` after its last byte arrived (an independent host that is always on time), and
both DDCMP links run their timers at their own deadlines. Used by the regression tests of
issue 9's measured findings (9600-baud start-up, 19200-baud first cycle, ALTOFF directly
followed by ALTON, spurious REP, replies in flight after a time-out).
"""

from __future__ import annotations

import heapq
import inspect
from collections.abc import Callable
from itertools import count

from emulator.controller import Controller
from emulator.faults import split_frames
from emulator.session import ControllerSession
from valter.kinematics import Puma560
from valter.protocol import AlterData, CycleRequest, Link, Message, MessageReceived, decode
from valter.protocol.timing import budget

CYCLE = 0.028


def _link(baud: int) -> Link:
    b = budget(baud)
    kwargs = {"rep_timeout": b.rep_timeout_s}
    params = inspect.signature(Link).parameters
    if "baud" in params:  # the line model of v2 (LNK-14); v1's link has none
        kwargs |= {"baud": baud, "ack_delay": b.ack_delay_s}
    return Link(**kwargs)


class PacedPair:
    """``program`` runs on the controller (``autostart`` "t"); ``reply(request)`` is the
    host's answer (None: none). ``paced_host``: the host's bytes are handed to the
    controller one at a time, each when its last bit has crossed (a paced pty, PHY-4), and
    the controller computes their arrival by its line model (TIM-10) instead of being told
    it."""

    def __init__(
        self,
        program: str,
        baud: int,
        *,
        host_s: float = 0.002,
        reply: Callable[[CycleRequest], AlterData | None] | None = None,
        timeout_cycles: int | None = None,
        paced_host: bool = False,
    ) -> None:
        b = budget(baud)
        tolerance = b.default_timeout_cycles if hasattr(b, "default_timeout_cycles") else 3
        self.controller = Controller(
            Puma560(), CYCLE, timeout_cycles=timeout_cycles if timeout_cycles else tolerance
        )
        self.controller.load(program, "t.v2")
        self.session = ControllerSession(
            self.controller,
            _link(baud),
            reply_lead=b.reply_lead,
            autostart="t",
            receive_baud=baud if paced_host else None,
        )
        self.paced_host = paced_host
        self.host = _link(baud)
        self.baud, self.host_s = baud, host_s
        self.reply = reply or (lambda r: AlterData(r.cycle & 0xFF))
        self.received: list[tuple[float, Message]] = []  # at the host
        self.now = 0.0
        self._tb = 10 / baud
        self._free = {"to_host": 0.0, "to_controller": 0.0}
        self._queue: list[tuple[float, int, str, object]] = []
        self._ticks: set[tuple[str, float]] = set()
        self._break: tuple[int, str] | None = None
        self._order = count()
        self.session.link.start(0.0)
        self.host.start(0.0)
        self._pump()

    # --- the line --------------------------------------------------------------------
    def _at(self, when: float, what: str, data: object) -> None:
        heapq.heappush(self._queue, (when, next(self._order), what, data))

    def break_request(self, cycle: int, how: str) -> None:
        """The first transmission of CYCLE_REQUEST ``cycle`` is corrupted on the line (one
        data byte flipped: the host NAKs it) or, with ``how`` "drop", lost."""
        self._break = (cycle, how)

    def _broken(self, data: bytes) -> bytes:
        cycle, how = self._break  # type: ignore[misc]
        at = data.find(bytes((0x02, cycle & 0xFF, cycle >> 8 & 0xFF)))
        if at < 8 or data[at - 8] != 0x81:
            return data
        self._break = None
        if how == "drop":
            end = at + data[at - 7] + 2
            return data[: at - 8] + data[end:]
        return data[: at + 3] + bytes((data[at + 3] ^ 0x40,)) + data[at + 4 :]

    def _write(self, direction: str, data: bytes) -> None:
        if direction == "to_host" and self._break is not None:
            data = self._broken(data)
        if direction == "to_controller" and self.paced_host:
            for byte in data:
                self._free[direction] = max(self.now, self._free[direction]) + self._tb
                self._at(self._free[direction], direction, bytes((byte,)))
            return
        for frame in split_frames(data):  # each frame is handed over as its last byte arrives
            start = max(self.now, self._free[direction])
            self._free[direction] = start + len(frame) * self._tb
            self._at(self._free[direction], direction, frame)

    def _pump(self) -> None:
        self._write("to_host", self.session.link.data_to_send())
        self._write("to_controller", self.host.data_to_send())
        for link, what in ((self.session.link, "tick_controller"), (self.host, "tick_host")):
            deadline = link.next_deadline()
            if deadline is not None and (what, deadline) not in self._ticks:
                self._ticks.add((what, deadline))
                self._at(max(deadline, self.now), what, None)

    def _handle(self, what: str, data: object) -> None:
        if what == "to_host":
            for event in self.host.receive(data, self.now):  # type: ignore[arg-type]
                if isinstance(event, MessageReceived):
                    message = decode(event.payload)
                    self.received.append((self.now, message))
                    if isinstance(message, CycleRequest):
                        self._at(self.now + self.host_s, "answer", message)
        elif what == "to_controller":
            self.session.on_bytes(data, self.now)  # type: ignore[arg-type]
        elif what == "answer":
            answer = self.reply(data)  # type: ignore[arg-type]
            if answer is not None:
                self.host.send(answer.encode(), self.now)
        elif what == "tick_host":
            self.host.tick(self.now)
        elif what == "tick_controller":
            self.session.tick(self.now)

    def run(self, cycles: int) -> None:
        """Run ``cycles`` controller cycles, everything on the line in between."""
        start = self.controller.cycle
        for k in range(start + 1, start + cycles + 1):
            self._until(k * CYCLE)
            self.session.run_cycle(self.now)
            self.session.tick(self.now)
            self._pump()

    def run_late(self, late_s: float) -> float:
        """Run the next cycle ``late_s`` late: from its boundary on the controller is
        paused (reads nothing, runs no timer), then, as the emulator's runner does, it
        reads what came, runs its timers and runs the cycle. Returns when it woke."""
        boundary = (self.controller.cycle + 1) * CYCLE
        woke = boundary + late_s
        held = self._until(woke, controller_paused_after=boundary)
        for what, data in held:
            self._handle(what, data)
        self.session.tick(woke)
        self.session.started_late_s = late_s
        self.session.run_cycle(woke)
        self.session.started_late_s = 0.0
        self.session.tick(woke)
        self._pump()
        return woke

    def _until(self, t: float, controller_paused_after: float | None = None) -> list:
        """Handle everything on the line up to ``t``; the controller's own events after
        ``controller_paused_after`` are returned instead (what a paused controller finds
        when it wakes). Leaves ``now`` at ``t``."""
        held = []
        while self._queue and self._queue[0][0] <= t:
            when, _, what, data = heapq.heappop(self._queue)
            paused = controller_paused_after is not None and when > controller_paused_after
            if paused and what in ("to_controller", "tick_controller"):
                held.append((what, data))
                continue
            self.now = max(self.now, when)
            self._handle(what, data)
            self._pump()
        self.now = t
        return held

    def host_send(self, message: Message) -> None:
        """The host sends ``message`` now."""
        self.host.send(message.encode(), self.now)
        self._pump()

    # --- what happened ---------------------------------------------------------------
    def of(self, kind: type) -> list:
        return [m for _, m in self.received if isinstance(m, kind)]

    def events(self, name: str) -> list[dict]:
        return [e for e in self.session.events if e["event"] == name]
