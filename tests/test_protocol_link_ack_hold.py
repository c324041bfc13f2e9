"""LNK-11's hold, from protocols/val2-alter.md alone: a controller MAY hold the ACK that
ack_delay made due at t_a when its next CYCLE_REQUEST is scheduled for T_j < t_a + W(ACK)
(or T_j has passed and the request is not on the line yet) and every frame it handed to
the line has left by max(t_a, T_j); the request then carries RESP = R, and the ACK MUST go
at max(t_a, T_j) + W(ACK) if the request has not. Driven on valter.protocol.Link with its
line model at 9600 baud (W(ACK) = 8 bytes = 8.33 ms), times in seconds."""

from __future__ import annotations

from valter.protocol import Link, link_up
from valter.protocol.ddcmp import ControlType, Framer
from valter.protocol.timing import byte_time

BAUD = 9600
W_ACK = 8 * byte_time(BAUD)
ACK_DELAY = 0.020


def _pair() -> tuple[Link, Link]:
    """A controller and a host link, running; the host has sent one data message that
    the controller accepted at t = 1.0 s, so an ACK is owed from t_a = 1.02 s."""
    ctl = Link(ack_delay=ACK_DELAY, rep_timeout=0.1, baud=BAUD)
    host = Link(ack_delay=ACK_DELAY, rep_timeout=0.1, baud=BAUD)
    link_up(ctl, host)
    ctl.data_to_send()
    ctl.line.reset()  # the start-up's frames have long left the line
    host.send(b"\x11" + bytes(10), 1.0)
    ctl.receive(host.data_to_send(), 1.0)
    ctl.data_to_send()
    return ctl, host


def _frames(wire: bytes) -> list:
    framer = Framer()
    return [f for f in framer.feed(wire) if not isinstance(f, Exception)]


def test_without_a_scheduled_request_the_ack_goes_when_ack_delay_expires() -> None:
    ctl, _ = _pair()
    ctl.tick(1.0 + ACK_DELAY)
    (ack,) = _frames(ctl.data_to_send())
    assert ack.type is ControlType.ACK and ack.resp == 1


def test_an_ack_due_just_before_the_request_rides_in_the_request() -> None:
    ctl, _ = _pair()
    t_a = 1.0 + ACK_DELAY
    ctl.data_due = t_j = t_a + W_ACK / 2  # the request is scheduled inside W(ACK) of t_a
    ctl.tick(t_a)
    assert ctl.data_to_send() == b"", "the ACK was not held for the request"
    assert ctl.next_deadline() == t_j + W_ACK  # the fallback
    ctl.send(b"\x10" + bytes(10), t_j)  # the CYCLE_REQUEST
    (request,) = _frames(ctl.data_to_send())
    assert request.resp == 1  # it carries the acknowledgement
    ctl.tick(t_j + W_ACK)
    assert ctl.data_to_send() == b"", "a separate ACK followed the request that carried it"


def test_after_a_stall_the_overdue_request_carries_the_ack() -> None:
    ctl, _ = _pair()
    ctl.data_due = 1.005  # the request's time passed during a stall of the controller
    ctl.tick(1.040)
    assert ctl.data_to_send() == b""
    ctl.send(b"\x10" + bytes(10), 1.040)
    assert _frames(ctl.data_to_send())[0].resp == 1


def test_the_held_ack_goes_at_the_fallback_if_no_request_came() -> None:
    ctl, _ = _pair()
    t_a = 1.0 + ACK_DELAY
    ctl.data_due = t_j = t_a + W_ACK / 2
    ctl.tick(t_a)
    ctl.tick(t_j + W_ACK)
    (ack,) = _frames(ctl.data_to_send())
    assert ack.type is ControlType.ACK


def test_no_hold_for_a_request_too_far_ahead_or_behind_a_busy_line() -> None:
    ctl, _ = _pair()
    t_a = 1.0 + ACK_DELAY
    ctl.data_due = t_a + 2 * W_ACK  # the ACK fits before the request: it goes now
    ctl.tick(t_a)
    assert _frames(ctl.data_to_send())[0].type is ControlType.ACK
    ctl, _ = _pair()
    ctl.line.send(40, t_a - 0.001)  # a 40-byte frame still on the line at t_a
    ctl.data_due = t_a + W_ACK / 2
    ctl.tick(t_a)
    assert _frames(ctl.data_to_send())[0].type is ControlType.ACK
