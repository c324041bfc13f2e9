"""Rules that v2 decided where v1 was silent or wrong, each checked from the spec's text
(protocols/val2-alter.md) against the reference link, sessions and `valter decode`."""

from __future__ import annotations

import json
import subprocess
import sys

from emulator.offset import AlterIncrement, AlterLimits, PathOffset
from gateway.session import HostSession, LinkNotice, NoticeKind, Started
from tests.test_emulator_session_wire import Wire
from valter import protocol
from valter.kinematics.rigid import IDENTITY
from valter.protocol.crc import crc16
from valter.protocol.ddcmp import DLE, DataFrame


def linked() -> tuple[protocol.Link, protocol.Link]:
    a, b = protocol.Link(ack_delay=0.01), protocol.Link(ack_delay=0.01)
    protocol.link_up(a, b)
    return a, b


def test_out_of_sequence_data_is_not_acknowledged() -> None:  # LNK-9
    a, b = linked()
    a.send(b"\x12", 0.0)
    frame = a.data_to_send()
    b.receive(frame, 0.0)
    b.tick(0.02)
    assert b.data_to_send()  # the ACK for the message accepted
    b.receive(frame, 0.03)  # the same message again: a duplicate
    b.tick(0.05)
    assert b.data_to_send() == b""  # v1 ACKed it once more


def test_ack_delay_counts_from_the_first_message_owed() -> None:  # LNK-11
    # outside finding 10: the timer starts when a message is accepted while none is owed
    # and is not restarted by the next; one ACK then acknowledges both
    a, b = linked()
    a.send(b"\x12", 0.0)
    b.receive(a.data_to_send(), 0.0)
    a.send(b"\x12", 0.008)
    b.receive(a.data_to_send(), 0.008)
    b.tick(0.0099)
    assert b.data_to_send() == b""
    b.tick(0.010)
    ack = b.data_to_send()
    assert ack[:2] == b"\x05\x01" and ack[3] == 2  # ACK, RESP = 2, at 10 ms (not 18 ms)


def test_sequence_numbers_restart_at_one_after_a_restart() -> None:  # LNK-1
    a, b = linked()
    for payload in (b"\x12", b"\x12"):
        a.send(payload, 0.0)
        b.receive(a.data_to_send(), 0.0)
    a.start(1.0)  # the peer restarts
    for _ in range(3):
        b.receive(a.data_to_send(), 1.0)
        a.receive(b.data_to_send(), 1.0)
    b.send(b"\x12", 1.0)
    frame = b.data_to_send()
    assert frame[4] == 1  # NUM
    assert any(isinstance(e, protocol.MessageReceived) for e in a.receive(frame, 1.0))


def test_a_frame_for_another_address_acknowledges_nothing() -> None:  # FRM-16
    a, _b = linked()
    a.send(b"\x12", 0.0)
    a.data_to_send()
    foreign = DataFrame(num=1, resp=1, data=b"\x12", addr=2).encode()
    assert not any(isinstance(e, protocol.MessageReceived) for e in a.receive(foreign, 0.0))
    assert a.outstanding == 1 and a.counters.rejected == {"address": 1}


def test_a_second_reply_for_a_cycle_is_a_duplicate_not_late() -> None:  # CYC-6
    wire = Wire()
    wire.cycle(3)  # the host answers every request at once
    request = wire.of(protocol.CycleRequest)[-1]
    wire.cycle()  # its reply was applied at this boundary
    wire.send(protocol.AlterData(request.cycle & 0xFF).encode())  # the same reply again
    counters = wire.session.counters
    assert counters.duplicate_replies == 1 and counters.late == 0  # v1: late 1, duplicates 0
    assert not wire.of(protocol.Error)


def test_the_host_end_reason_is_not_checked_but_counted() -> None:  # MSG-10
    wire = Wire()
    wire.cycle(4)
    wire.send(protocol.AlterEnd(4, protocol.EndReason.PROGRAM).encode())
    wire.cycle()
    assert wire.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.HOST_REQUEST
    assert wire.session.counters.host_end_other_reason == 1


def test_non_cumulative_sessions_announce_reachable_total_limits() -> None:  # LIM-4
    non_cumulative, cumulative = Wire(mode=2), Wire(mode=3)
    non_cumulative.cycle(2)
    cumulative.cycle(2)
    start = non_cumulative.of(protocol.AlterStart)[0]
    assert start.total_limit_deg == 2.047 and start.total_limit_mm == 20.0
    assert cumulative.of(protocol.AlterStart)[0].total_limit_deg == 5.0


def test_clamped_excess_is_discarded_in_cumulative_mode() -> None:  # LIM-3
    alter = PathOffset(
        protocol.AlterMode.CUMULATIVE | protocol.AlterMode.WORLD,
        internal=False,
        limits=AlterLimits(2.0, 0.5, 1.0, 5.0),
        timeout_cycles=3,
        start_rotation=IDENTITY[0],
    )
    for _ in range(3):
        alter.take(AlterIncrement(dx=0.8))
    assert alter.offset[0] == 1.0  # held at the total limit
    alter.take(AlterIncrement(dx=-0.5))
    assert alter.offset[0] == 0.5  # not 1.9: the 1.4 mm cut away is gone


def test_controller_ends_alter_on_error_version() -> None:  # VER-4, SES-6
    wire = Wire()
    wire.cycle(3)
    wire.send(protocol.Error(3, protocol.ErrorCode.VERSION, 3).encode())
    wire.cycle()
    tail = wire.received[-3:]
    assert isinstance(tail[0], protocol.Error) and tail[0].code is protocol.ErrorCode.VERSION
    assert tail[0].arg == protocol.PROTOCOL_VERSION
    assert isinstance(tail[1], protocol.AlterEnd) and tail[1].reason is protocol.EndReason.ERROR
    assert isinstance(tail[2], protocol.LocationReport)
    message = next(e for e in wire.session.events if e["event"] == "error")["message"]
    assert "val2-alter/3" in message and "val2-alter/2" in message
    # MSG-12: the arm stops at the next boundary, which the ERROR carries, one more than
    # the ALTER_END (the last request); the program stops (VER-4)
    assert tail[0].cycle == (tail[1].cycle + 1) & 0xFFFF
    assert not wire.session.controller.running


def test_a_silent_v1_host_is_named_as_a_likely_cause() -> None:  # VER-5
    wire = Wire()
    wire.reply = lambda r: None  # a v1 host cannot decode the ALTER_START: it never answers
    wire.cycle(12)
    end = next(e for e in wire.session.events if e["event"] == "alter_end")
    assert end["reason"] == "ERROR" and "val2-alter/2" in end["hint"]


def test_a_stop_that_is_not_a_time_out_names_no_version_cause() -> None:  # VER-5
    wire = Wire()
    wire.reply = lambda r: None
    wire.cycle(2)  # requests sent, no reply yet, far from the time-out
    wire.session.controller.stop(protocol.ErrorCode.JOINT_LIMIT, "*Joint 1 at limit*")
    wire.cycle(2)
    end = next(e for e in wire.session.events if e["event"] == "alter_end")
    assert end["reason"] == "ERROR" and "hint" not in end  # VER-5 is for a CYC-5 time-out


def host_on_link(baud: int | None = None) -> tuple[HostSession, protocol.Link]:
    """A host session whose link is up with a controller link (``baud``: the host's line
    model's rate; None: no line model)."""
    controller = protocol.Link()
    host = HostSession(19200, protocol.Link() if baud is None else protocol.Link(baud=baud))
    controller.start(0.0)
    host.start(0.0)
    for _ in range(3):
        host.feed(controller.data_to_send(), 0.0)
        controller.receive(host.data_to_send(), 0.0)
    return host, controller


def deliver(controller: protocol.Link, host: HostSession, payload: bytes) -> list:
    controller.send(payload, 0.0)
    return host.feed(controller.data_to_send(), 0.0)


def from_host(controller: protocol.Link, host: HostSession) -> list:
    events = controller.receive(host.data_to_send(), 0.0)
    return [protocol.decode(e.payload) for e in events if isinstance(e, protocol.MessageReceived)]


def test_host_refuses_a_v1_alter_start_and_answers_no_request() -> None:  # VER-3
    host, controller = host_on_link()
    v1 = protocol.AlterStart(protocol.AlterMode.CUMULATIVE, first_cycle=7).encode()[:17]
    events = deliver(controller, host, v1)
    notice = next(e for e in events if isinstance(e, LinkNotice))
    assert notice.kind is NoticeKind.VERSION
    assert "val2-alter/1" in notice.detail and "val2-alter/2" in notice.detail
    sent = from_host(controller, host)
    assert sent == [protocol.Error(7, protocol.ErrorCode.VERSION, protocol.PROTOCOL_VERSION)]
    deliver(controller, host, protocol.CycleRequest(7).encode())
    assert host.alter is None and host.counters["requests_without_alter"] == 1


def test_host_reports_unreachable_limits_and_capping() -> None:  # LIM-4, LIM-5
    host, controller = host_on_link()
    events = deliver(
        controller,
        host,
        protocol.AlterStart(protocol.AlterMode.WORLD, total_limit_deg=5.0).encode(),
    )
    started = next(e for e in events if isinstance(e, Started))
    assert started.unreachable == ("total_limit_deg",)
    assert host.counters["total_limit_unreachable"] == 1
    deliver(controller, host, protocol.CycleRequest(0).encode())
    host.reply(protocol.AlterData(0, dx=20.47), 0.0)
    assert host.counters["capped_at_wire_range"] == 1
    host.reply(protocol.AlterData(0), 0.0)  # a second reply for request 0: not sent (CYC-9)
    assert host.counters["reply_refused_duplicate"] == 1
    assert len(from_host(controller, host)) == 1


def decode_cli(data: bytes) -> tuple[int, list[dict]]:
    result = subprocess.run(
        [sys.executable, "-m", "valter.cli", "decode", "--hex", data.hex(" ")],
        capture_output=True,
        text=True,
        check=False,
    )
    return result.returncode, [json.loads(line) for line in result.stdout.splitlines()]


def test_decode_refuses_a_location_report_with_o_190() -> None:  # MSG-9
    report = bytearray(protocol.LocationReport(0, 0, 0, 0, 0, 0, 0, (0,) * 6).encode())
    report[15:19] = (190_000).to_bytes(4, "little", signed=True)
    code, rows = decode_cli(DataFrame(num=1, resp=0, data=bytes(report)).encode())
    assert code == 1 and "O = 190" in rows[0]["message_error"]


def test_decode_prints_maintenance_frames_as_captured() -> None:  # FRM-4
    header = bytes((DLE, 1, 0x00, 7, 9, 1))
    frame = (
        header
        + crc16(header).to_bytes(2, "little")
        + b"\x42"
        + crc16(b"\x42").to_bytes(2, "little")
    )
    code, rows = decode_cli(frame)
    assert code == 0 and rows[0]["kind"] == "maintenance" and rows[0]["hex"] == frame.hex(" ")


def test_the_host_knows_before_the_controller_that_a_reply_will_be_late() -> None:  # CYC-3
    controller = protocol.Link()
    host = HostSession(19200, protocol.Link(baud=19200))
    controller.start(0.0)
    host.start(0.0)
    for _ in range(3):
        host.feed(controller.data_to_send(), 0.0)
        controller.receive(host.data_to_send(), 0.0)
    deliver(
        controller, host, protocol.AlterStart(protocol.AlterMode.CUMULATIVE, first_cycle=5).encode()
    )
    controller.send(protocol.CycleRequest(5).encode(), 0.0)
    host.feed(controller.data_to_send(), 0.0099)  # the request's last byte, 9.9 ms on
    host.reply(protocol.AlterData(5), 0.012)  # within D = 5.16 ms: on time
    controller.send(protocol.CycleRequest(6).encode(), 0.028)
    host.feed(controller.data_to_send(), 0.0379)
    host.reply(protocol.AlterData(6), 0.050)  # 12 ms after: its last byte lands after 28 ms - 1 ms
    assert host.counters.get("replies_late") == 1


def test_strt_during_start_up_is_answered_with_stack_again() -> None:  # LNK-3
    from valter.protocol.ddcmp import strt

    b = protocol.Link()
    b.start(0.0)
    b.data_to_send()
    b.receive(strt().encode(), 0.0)
    assert b.state is protocol.LinkState.ASTRT and b.data_to_send()[1] == 7  # STACK
    b.receive(strt().encode(), 0.5)  # the peer repeated its STRT
    assert b.state is protocol.LinkState.ASTRT and b.data_to_send()[1] == 7


def test_reserved_status_bits_are_ignored_by_the_host() -> None:  # MSG-6
    host, controller = host_on_link()
    deliver(controller, host, protocol.AlterStart(protocol.AlterMode.CUMULATIVE).encode())
    events = deliver(controller, host, protocol.CycleRequest(0, protocol.Status(0x81)).encode())
    request = next(e for e in events if isinstance(e, protocol.CycleRequest))
    assert request.status & protocol.Status.MOVING and int(request.status) == 0x81


def test_sessions_remember_only_the_one_before() -> None:  # CYC-7, bounded memory
    from tests.paced_pair import PacedPair
    from tests.test_protocol_v2_findings import BACK_TO_BACK

    pair = PacedPair(BACK_TO_BACK, 19200)
    pair.run(400)
    ended = pair.session._ended
    assert ended is not None and ended.previous is None


def test_vector_json_names_are_the_ones_msg16_and_frm3_give() -> None:  # MSG-16, FRM-3
    # outside finding 11: the vectors used names the spec did not give
    import json
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent / "protocols"
    spec = (root / "val2-alter.md").read_text()
    msg16 = spec.split("**MSG-16**", 1)[1].split("\n- **", 1)[0]
    frm3 = spec.split("**FRM-3**", 1)[1].split("\n- **", 1)[0]
    named = set(re.findall(r"`([a-z_]+)`", msg16))
    vectors = json.loads((root / "vectors" / "messages.json").read_text())["vectors"]
    for vector in vectors:
        message = vector["message"]
        if message["type"] in ("CYCLE_REQUEST", "LOCATION_REPORT"):
            assert set(message) - {"type", "cycle", "status"} <= named, vector["name"]
    reasons = set(
        re.findall(r'"nak_reason": *"([A-Z_]+)"', (root / "vectors" / "frames.json").read_text())
    )
    assert reasons and reasons <= set(re.findall(r"`([A-Z_]+)`", frm3))


def test_the_host_drops_a_reply_whose_boundary_has_passed() -> None:  # CYC-9
    # outside finding 5: after a host stall the replies to requests read together were
    # all sent, already late, and pushed the current reply late too
    host, controller = host_on_link(baud=19200)
    deliver(
        controller, host, protocol.AlterStart(protocol.AlterMode.CUMULATIVE, first_cycle=5).encode()
    )
    for k, when in ((5, 0.0), (6, 0.028), (7, 0.056)):  # read at once after a 60 ms stall
        controller.send(protocol.CycleRequest(k).encode(), when)
    host.feed(controller.data_to_send(), 0.0660)
    for k in (5, 6, 7):  # L = 1: 5 and 6 can only be late, 7 is still on time
        host.reply(protocol.AlterData(k), 0.0661)
    assert host.counters.get("replies_stale_dropped") == 2
    replies = [m for m in from_host(controller, host) if isinstance(m, protocol.AlterData)]
    assert [r.cycle for r in replies] == [7]


def test_the_host_knows_before_computing_which_replies_it_will_not_send() -> None:  # CYC-9
    # independent review: the corrector was stepped for replies then dropped, so its
    # cumulative total drifted from the offset the controller had
    host, controller = host_on_link(baud=19200)
    assert host.refusal(protocol.CycleRequest(5)) == "no_session"
    deliver(
        controller, host, protocol.AlterStart(protocol.AlterMode.CUMULATIVE, first_cycle=5).encode()
    )
    for k, when in ((5, 0.0), (6, 0.028), (7, 0.056)):
        controller.send(protocol.CycleRequest(k).encode(), when)
    host.feed(controller.data_to_send(), 0.0660)
    assert [host.refusal(protocol.CycleRequest(k)) for k in (5, 6, 7)] == ["stale", "stale", None]
    assert host.refusal(protocol.CycleRequest(9)) == "wrong_cycle"  # not requested yet
    host.reply(protocol.AlterData(7), 0.0661)
    assert host.refusal(protocol.CycleRequest(7)) == "duplicate"


def test_no_reply_goes_out_while_no_session_is_active() -> None:  # CYC-9
    host, controller = host_on_link()
    host.reply(protocol.AlterData(3), 0.0)
    assert host.counters.get("reply_refused_no_session") == 1
    assert not [m for m in from_host(controller, host) if isinstance(m, protocol.AlterData)]
