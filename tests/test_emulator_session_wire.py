"""ControllerSession in process: the controller side of protocols/val2-alter.md against a
host Link on virtual time (no ptys), for the rules the process tests do not reach."""

from __future__ import annotations

import itertools
from collections.abc import Callable

from emulator.controller import Controller
from emulator.session import ControllerSession
from tests.alter_locations import LOCATIONS
from valter import protocol
from valter.kinematics import Puma560

PROGRAM = (
    """\
.PROGRAM t()
    SPEED 20 ALWAYS
    ALTON {mode}
    MOVES b
    ALTOFF
    MOVES a
.END
"""
    + LOCATIONS
)
CYCLE = 0.028


class Wire:
    """A session and a host link joined back to back; the host answers with ``reply``."""

    def __init__(self, reply_lead: int = 1, mode: int = 3, feedback_joints: int = 2) -> None:
        self.controller = Controller(Puma560())
        self.controller.load(PROGRAM.format(mode=mode), "t.v2")
        self.session = ControllerSession(
            self.controller,
            protocol.Link(rep_timeout=(reply_lead + 1) * CYCLE),
            reply_lead=reply_lead,
            feedback_joints=feedback_joints,
            autostart="t",
        )
        self.host = protocol.Link(rep_timeout=(reply_lead + 1) * CYCLE)
        self.received: list[protocol.Message] = []
        self.reply: Callable[[protocol.CycleRequest], protocol.AlterData | None] = lambda r: (
            protocol.AlterData(r.cycle & 0xFF)
        )
        self.now = 0.0
        self.session.link.start(0.0)
        self.host.start(0.0)
        self.exchange()

    def exchange(self) -> None:
        for _ in range(3):
            for event in self.host.receive(self.session.link.data_to_send(), self.now):
                if isinstance(event, protocol.MessageReceived):
                    message = protocol.decode(event.payload)
                    self.received.append(message)
                    if isinstance(message, protocol.CycleRequest):
                        answer = self.reply(message)
                        if answer is not None:
                            self.host.send(answer.encode(), self.now)
            data = self.host.data_to_send()
            if data:
                self.session.on_bytes(data, self.now)

    def send(self, payload: bytes) -> None:
        self.host.send(payload, self.now)
        self.exchange()

    def cycle(self, count: int = 1) -> None:
        for _ in range(count):
            self.now += CYCLE
            self.session.run_cycle(self.now)
            self.session.tick(self.now)
            self.exchange()

    def of(self, kind: type) -> list:
        return [m for m in self.received if isinstance(m, kind)]


def test_location_query_during_alter_follows_the_next_request():
    wire = Wire()
    wire.cycle(4)
    wire.send(protocol.LocationQuery().encode())
    assert not isinstance(wire.received[-1], protocol.LocationReport)  # held for the next request
    wire.cycle()
    assert isinstance(wire.received[-2], protocol.CycleRequest) and wire.received[-2].cycle == 5
    assert isinstance(wire.received[-1], protocol.LocationReport) and wire.received[-1].cycle == 4


def test_many_location_queries_during_alter_get_one_report_after_the_next_request():
    """SES-13: a host querying faster than the line can carry reports gets one, the latest,
    after the next request; the controller queues no backlog."""
    wire = Wire()
    wire.cycle(4)
    for _ in range(50):
        wire.send(protocol.LocationQuery().encode())
    wire.cycle()
    reports = [i for i, m in enumerate(wire.received) if isinstance(m, protocol.LocationReport)]
    after = [i for i in reports if i > len(wire.received) - 3]
    assert len(after) == 1 and isinstance(wire.received[after[0] - 1], protocol.CycleRequest)
    assert wire.session.counters.location_queries > 1  # (the host link's window lets 15 by)
    wire.cycle(6)  # the rest of the queries: still at most one report per request in ALTER
    kinds = [type(m) for m in wire.received[after[0] + 1 :]]
    if protocol.AlterEnd in kinds:  # (the host's replies wait behind its queries: it may time out)
        kinds = kinds[: kinds.index(protocol.AlterEnd)]
    assert all(not (a is b is protocol.LocationReport) for a, b in itertools.pairwise(kinds))
    assert wire.session.counters.location_queries == 50


def test_host_alter_end_ends_alter_at_the_next_boundary_and_the_program_goes_on():
    wire = Wire()
    wire.cycle(5)
    wire.send(protocol.AlterEnd(5, protocol.EndReason.HOST_REQUEST).encode())
    wire.cycle()
    end = wire.of(protocol.AlterEnd)[-1]
    assert end.reason is protocol.EndReason.HOST_REQUEST and end.cycle == 5
    assert isinstance(wire.received[-1], protocol.LocationReport)
    assert wire.controller.running
    wire.cycle(3)
    assert max(r.cycle for r in wire.of(protocol.CycleRequest)) == 5  # no requests after the end
    events = [e["event"] for e in wire.session.events]
    assert "alter_end" in events and "program_end" not in events


def test_replies_without_alter_get_not_active_except_those_in_flight():
    wire = Wire()
    wire.send(protocol.AlterData(9).encode())  # the program has not started ALTER yet
    assert wire.of(protocol.Error)[-1].code is protocol.ErrorCode.NOT_ACTIVE
    assert wire.of(protocol.Error)[-1].arg == 0x11
    wire.reply = lambda r: None
    wire.cycle(40)  # ALTON at 1, the host stops answering: REPLY_TIMEOUT
    assert wire.of(protocol.Error)[-1].code is protocol.ErrorCode.REPLY_TIMEOUT
    last = wire.of(protocol.AlterEnd)[-1].cycle
    errors = len(wire.of(protocol.Error))
    wire.send(protocol.AlterData(last & 0xFF).encode())  # the reply to the last request, in flight
    assert len(wire.of(protocol.Error)) == errors and wire.session.counters.late == 1


def test_malformed_and_controller_only_messages_get_protocol_errors():
    wire = Wire()
    wire.send(b"\x11\x01")  # ALTER_DATA, 2 bytes instead of 11
    wire.send(protocol.CycleRequest(3).encode())  # only the controller sends these
    wire.send(b"\x7f")
    assert [(e.code, e.arg) for e in wire.of(protocol.Error)] == [
        (protocol.ErrorCode.PROTOCOL, 0x11),
        (protocol.ErrorCode.PROTOCOL, 0x02),
        (protocol.ErrorCode.PROTOCOL, 0x7F),
    ]
    assert wire.session.counters.protocol_errors == 3


def setpoint_x(reply_lead: int, dx_at: int | None) -> tuple[dict[int, float], Wire]:
    """X (mm) of the set-point per cycle when the reply to request ``dx_at`` carries 1 mm."""
    wire = Wire(reply_lead=reply_lead)
    wire.reply = lambda r: protocol.AlterData(r.cycle & 0xFF, dx=1.0 if r.cycle == dx_at else 0.0)
    xs = {}
    for _ in range(9):
        wire.cycle()
        xs[wire.controller.cycle] = wire.controller.robot.fk(wire.controller.setpoint).x
    return xs, wire


def test_reply_lead_2_applies_the_reply_to_request_j_in_cycle_j_plus_2():
    altered, wire = setpoint_x(2, dx_at=4)
    nominal, _ = setpoint_x(2, dx_at=None)
    start = wire.of(protocol.AlterStart)[0]
    assert start.reply_lead == 2 and start.first_cycle == 2
    assert not any(r.status & protocol.Status.REPLY_MISSED for r in wire.of(protocol.CycleRequest))
    offset = {c: round(altered[c] - nominal[c], 3) for c in altered}
    assert offset == {c: (1.0 if c >= 6 else 0.0) for c in altered}


def test_feedback_joints_rotate_round_robin():
    wire = Wire(feedback_joints=4)
    wire.cycle(5)
    requests = wire.of(protocol.CycleRequest)
    assert [r.joint_numbers() for r in requests[:3]] == [(1, 2, 3, 4), (5, 6, 1, 2), (3, 4, 5, 6)]
    assert wire.of(protocol.AlterStart)[0].feedback_joints == 4


def test_host_fault_stops_the_arm_and_ends_alter_with_error():
    wire = Wire()
    wire.cycle(4)
    wire.send(protocol.Error(4, protocol.ErrorCode.HOST_FAULT, 17).encode())
    wire.cycle()
    assert wire.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.ERROR
    assert not [
        e for e in wire.of(protocol.Error) if e.code is protocol.ErrorCode.HOST_FAULT
    ]  # not echoed
    assert not wire.controller.running
    host_errors = [e for e in wire.session.events if e["event"] == "host_error"]
    assert host_errors[0]["name"] == "HOST_FAULT" and host_errors[0]["arg"] == 17
