"""The host side of protocols/val2-alter.md: a thin adapter over the shared sans-I/O
:class:`~valter.protocol.link.Link` and :class:`~valter.protocol.alter_session.AlterSession`.

:class:`HostSession` turns link events into application events (:data:`SessionEvent`:
:class:`Started`, :class:`LinkNotice`, and the controller's CYCLE_REQUEST,
LOCATION_REPORT, ALTER_END and ERROR messages as decoded) and sends the host's messages
(ALTER_DATA, ALTER_END, ERROR HOST_FAULT, ERROR VERSION). The cycle rules are the session
machine's, the same object the controller uses, so the host knows before the controller
does whether a reply will be on time (``replies_late`` counts the ones that will not). No
I/O: the daemon feeds it bytes and writes what :meth:`HostSession.data_to_send` returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from valter import protocol
from valter.protocol.alter_session import AlterSession, Verdict
from valter.protocol.messages import STEP_MAX_DEG, STEP_MAX_MM
from valter.protocol.timing import budget, frame_bytes


@dataclass(frozen=True, slots=True)
class Started:
    """ALTER_START arrived: the session's parameters and the host deadline D (s, TIM-4).
    ``unreachable``: limits the controller announced that a non-cumulative offset can never
    reach (LIM-4: a controller that follows the spec announces none)."""

    start: protocol.AlterStart
    deadline_s: float
    unreachable: tuple[str, ...] = ()


class NoticeKind(StrEnum):
    UP = "up"
    RESTARTED = "restarted"
    REJECTED = "rejected"  # a frame failed its checks
    RETRANSMITTING = "retransmitting"
    BAD_MESSAGE = "bad_message"  # a protocol error (MSG-3, MSG-4)
    VERSION = "version"  # an ALTER_START of another protocol version, refused (VER-3)


@dataclass(frozen=True, slots=True)
class LinkNotice:
    """Link-level news for the log and the counters."""

    kind: NoticeKind
    detail: str = ""


#: What :class:`HostSession` reports: a session :class:`Started`, :class:`LinkNotice` news,
#: or a message from the controller, passed on as decoded: a CYCLE_REQUEST of the active
#: session (one outside a session is counted and dropped), a LOCATION_REPORT (the
#: controller's full location), an ALTER_END (the controller ended ALTER, ``reason``) or
#: an ERROR.
SessionEvent = (
    Started
    | protocol.CycleRequest
    | protocol.LocationReport
    | protocol.AlterEnd
    | protocol.Error
    | LinkNotice
)


@dataclass
class AlterState:
    """The active ALTER session: its ALTER_START, the host deadline (s, from the request's
    last byte), the last request's cycle (16-bit, as on the wire) and the shared session
    machine."""

    start: protocol.AlterStart
    deadline_s: float
    machine: AlterSession
    request_wire_s: float = 0.0
    last_cycle: int | None = None
    requests: int = 0


@dataclass
class HostSession:
    """Host protocol state over a DDCMP :class:`Link` at ``baud``."""

    baud: int
    link: protocol.Link = field(default_factory=protocol.Link)
    alter: AlterState | None = None
    counters: dict[str, int] = field(default_factory=dict)

    def _count(self, name: str) -> None:
        self.counters[name] = self.counters.get(name, 0) + 1

    def start(self, now: float) -> None:
        """(Re)start the link: STRT, repeated by the link until the controller answers."""
        self.alter = None
        self.link.start(now, new_line=True)  # called when the port was (re)opened

    def feed(self, data: bytes, now: float) -> list[SessionEvent]:
        """Bytes read from the line at ``now`` -> application events, in order."""
        return self._events(self.link.receive(data, now), now)

    def feed_ns(self, data: bytes, read_ns: int) -> list[SessionEvent]:
        """:meth:`feed` with the read time in monotonic nanoseconds."""
        return self.feed(data, read_ns / 1e9)

    def tick(self, now: float) -> list[SessionEvent]:
        return self._events(self.link.tick(now), now)

    def next_deadline(self) -> float | None:
        return self.link.next_deadline()

    def data_to_send(self) -> bytes:
        return self.link.data_to_send()

    def refusal(self, request: protocol.CycleRequest) -> str | None:
        """Why a reply to ``request`` would not be sent, before it is computed (so the
        correction is not stepped for a reply the controller never gets): ``no_session``,
        ``wrong_cycle`` (it names no request of the session), ``duplicate`` (answered
        already) or ``stale`` (request k once request k + L has come: its boundary has
        passed, CYC-9); None: it would be sent."""
        alter = self.alter
        if alter is None:
            return "no_session"
        machine = alter.machine
        full = machine.names(request.cycle & 0xFF)
        if full is None or full != machine.full_cycle(request.cycle):
            return "wrong_cycle"
        if machine.answered(full):
            return "duplicate"
        if _boundary_passed(machine, full):
            return "stale"
        return None

    def reply(self, data: protocol.AlterData, now: float) -> None:
        """Queue the ALTER_DATA answering a request (sent at once: the window is open).
        A second reply to a request, or one naming no request, is not sent (CYC-9) and is
        counted; nor is a stale one, to a request k once request k + L has come (its
        boundary has passed: ``replies_stale_dropped``); a reply the controller will find
        late (by the line model) is sent and counted as ``replies_late``; a non-cumulative
        reply at the edge of the ALTER_DATA range is counted as ``capped_at_wire_range``
        (LIM-5)."""
        alter = self.alter
        if alter is None:  # CYC-9: no reply while no session is active
            self._count("reply_refused_no_session")
            return
        line = self.link.line
        arrival = line.start(now) + _REPLY_BYTES * line.tb
        judged = alter.machine.judge(data, arrival, keep=False)
        verdict = judged.verdict
        if verdict in (Verdict.DUPLICATE, Verdict.WRONG_CYCLE):
            self._count(f"reply_refused_{verdict.value}")
            return
        if verdict is Verdict.LATE:
            machine, request = alter.machine, judged.request
            if request is not None and _boundary_passed(machine, request):
                self._count("replies_stale_dropped")  # its boundary has passed (CYC-9)
                return
            self._count("replies_late")
        if not alter.start.cumulative and _at_wire_edge(data):
            self._count("capped_at_wire_range")
        self.link.send(data.encode(), now)

    def _cycle_field(self) -> int:
        alter = self.alter
        assert alter is not None
        return alter.last_cycle if alter.last_cycle is not None else alter.start.first_cycle

    def request_end(self, now: float) -> None:
        """Ask the controller to end ALTER (ALTER_END reason HOST_REQUEST, MSG-10)."""
        if self.alter is not None and self.link.running:
            end = protocol.AlterEnd(self._cycle_field(), protocol.EndReason.HOST_REQUEST)
            self.link.send(end.encode(), now)
            self._count("alter_end_sent")

    def fault(self, arg: int, now: float) -> None:
        """Send ERROR HOST_FAULT (the controller stops the arm and ends ALTER, SES-7)."""
        if self.alter is not None and self.link.running:
            error = protocol.Error(self._cycle_field(), protocol.ErrorCode.HOST_FAULT, arg)
            self.link.send(error.encode(), now)
            self._count("host_fault_sent")

    def _events(self, link_events: list, now: float) -> list[SessionEvent]:
        out: list[SessionEvent] = []
        for ev in link_events:
            if isinstance(ev, protocol.MessageReceived):
                self._message(ev.payload, now, out)
            elif isinstance(ev, protocol.LinkUp):
                self._count("link_up")
                out.append(LinkNotice(NoticeKind.UP))
            elif isinstance(ev, protocol.LinkRestarted):
                self._count("link_restarted")
                self.alter = None
                out.append(LinkNotice(NoticeKind.RESTARTED, f"{ev.lost} messages lost"))
            elif isinstance(ev, protocol.FrameRejected):
                self._count("frames_rejected")
                out.append(LinkNotice(NoticeKind.REJECTED, ev.error.kind))
            elif isinstance(ev, protocol.Retransmitting):
                self._count("retransmissions")
                out.append(
                    LinkNotice(NoticeKind.RETRANSMITTING, f"{ev.count} after NAK {ev.reason}")
                )
        return out

    def _message(self, payload: bytes, now: float, out: list[SessionEvent]) -> None:
        try:
            msg = protocol.decode(payload)
        except protocol.VersionError as exc:
            self._refuse_version(payload, exc, now, out)
            return
        except protocol.MessageError as exc:
            self._count("bad_messages")
            out.append(LinkNotice(NoticeKind.BAD_MESSAGE, str(exc)))
            return
        if isinstance(msg, protocol.CycleRequest):
            alter = self.alter
            if alter is None:
                self._count("requests_without_alter")
                return
            machine = alter.machine
            cycle = machine.full_cycle(msg.cycle)
            machine.anchor(cycle, now - alter.request_wire_s)  # it left at its boundary (TIM-3)
            machine.requested(cycle)
            alter.last_cycle = msg.cycle
            alter.requests += 1
            out.append(msg)
        elif isinstance(msg, protocol.AlterStart):
            self._start(msg, out)
        elif isinstance(msg, protocol.LocationReport):
            out.append(msg)
        elif isinstance(msg, protocol.AlterEnd):
            self.alter = None
            self._count("alter_ended")
            out.append(msg)
        elif isinstance(msg, protocol.Error):
            self._count("controller_errors")
            out.append(msg)
        else:  # MSG-4: a host-only type from the controller; not answered (MSG-3)
            self._count("bad_messages")
            out.append(LinkNotice(NoticeKind.BAD_MESSAGE, f"{msg.TYPE.name} from the controller"))

    def _start(self, msg: protocol.AlterStart, out: list[SessionEvent]) -> None:
        if self.alter is not None:
            self._count("alter_replaced")  # SES-3: the old session is over
        b = budget(
            self.baud,
            cycle_s=msg.cycle_us / 1e6,
            feedback_joints=msg.feedback_joints,
            reply_lead=msg.reply_lead,
        )
        machine = AlterSession(msg, msg.first_cycle)
        self.alter = AlterState(msg, b.host_deadline_s, machine, b.request_wire_s)
        self._count("alter_started")
        unreachable: tuple[str, ...] = ()
        if not msg.mode & protocol.AlterMode.CUMULATIVE:
            unreachable = tuple(
                name
                for name, limit, edge in (
                    ("total_limit_mm", msg.total_limit_mm, STEP_MAX_MM),
                    ("total_limit_deg", msg.total_limit_deg, STEP_MAX_DEG),
                )
                if limit > edge
            )
            if unreachable:
                self._count("total_limit_unreachable")  # LIM-4, reported (LIM-5)
        out.append(Started(msg, b.host_deadline_s, unreachable))

    def _refuse_version(
        self, payload: bytes, exc: protocol.VersionError, now: float, out: list[SessionEvent]
    ) -> None:
        """VER-3: answer no request of the session, send ERROR VERSION, report."""
        self.alter = None
        self._count("version_refused")
        first = int.from_bytes(payload[15:17], "little") if len(payload) >= 17 else 0
        if self.link.running:
            error = protocol.Error(first, protocol.ErrorCode.VERSION, protocol.PROTOCOL_VERSION)
            self.link.send(error.encode(), now)
        out.append(LinkNotice(NoticeKind.VERSION, str(exc)))


#: bytes on the wire of a reply (TIM-2)
_REPLY_BYTES = frame_bytes("ALTER_DATA")


def _boundary_passed(machine: AlterSession, request: int) -> bool:
    """Request ``request``'s reply boundary has passed: request k + L has come (CYC-9)."""
    return (machine.latest or 0) >= request + machine.lead


def _at_wire_edge(data: protocol.AlterData) -> bool:
    """A component at the end of the 12-bit ALTER_DATA range: the host had to cap it."""
    return any(abs(v) >= STEP_MAX_MM for v in data.vector[:3]) or any(
        abs(v) >= STEP_MAX_DEG for v in data.vector[3:]
    )
