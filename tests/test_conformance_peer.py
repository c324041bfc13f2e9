"""The suite's own DDCMP station against the shared reference Link over a real pty: the
two independent implementations of the spec's link rules must interoperate (start-up,
data both ways with piggy-backed acknowledgement, NAK recovery, REP both ways)."""

from __future__ import annotations

import os
import time

from valter.conformance.line import Line, Rx, Tx
from valter.conformance.peer import Delivered, Peer
from valter.protocol import Link, LinkUp, MessageReceived
from valter.protocol.ddcmp import ControlFrame, ControlType, DataFrame, Framer, NakReason


class Reference:
    """The shared Link on the slave end of the suite's pty."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        self.link = Link(rep_timeout=0.2)
        self.got: list[bytes] = []
        self.ups = 0

    def pump(self) -> None:
        try:
            data = os.read(self.fd, 4096)
        except BlockingIOError:
            data = b""
        events = self.link.receive(data, time.monotonic()) if data else []
        events += self.link.tick(time.monotonic())
        for event in events:
            if isinstance(event, MessageReceived):
                self.got.append(event.payload)
            elif isinstance(event, LinkUp):
                self.ups += 1
        out = self.link.data_to_send()
        if out:
            os.write(self.fd, out)


def run(peer: Peer, ref: Reference, done, timeout: float = 5.0) -> list:
    seen: list = []
    end = time.monotonic() + timeout
    while not done(seen):
        assert time.monotonic() < end, seen[-5:]
        ref.pump()
        seen += peer.poll(0.002)
    return seen


def delivered(seen: list) -> list[bytes]:
    return [x.payload for x in seen if isinstance(x, Delivered)]


def test_the_suites_station_and_the_reference_link_interoperate(tmp_path):
    line = Line(38400, pty_link=tmp_path / "line")
    ref = Reference(str(tmp_path / "line"))
    try:
        peer = Peer(line)
        ref.link.start(time.monotonic())
        peer.start()
        run(peer, ref, lambda _: peer.running and ref.link.running)
        # data both ways, numbered from 1, acknowledged by piggy-backing or a late ACK
        peer.send(b"\x12")
        run(peer, ref, lambda _: ref.got == [b"\x12"])
        ref.link.send(b"\x04\x01\x00\x01", time.monotonic())
        seen = run(peer, ref, lambda s: delivered(s) == [b"\x04\x01\x00\x01"])
        assert peer.log.delivered_nums == [1] and peer.log.sent_nums == [1]
        run(peer, ref, lambda _: ref.link.outstanding == 0 and not peer.unacked)
        # our NAK of their next message: the reference retransmits the same number
        nums: list[int] = []
        peer.accept = lambda frame: bool(nums.append(frame.num)) or len(nums) > 1
        ref.link.send(b"\x12", time.monotonic())
        seen = run(peer, ref, lambda s: delivered(s) == [b"\x12"])
        assert nums == [2, 2] and ref.link.counters.naks_received == 1
        peer.accept = None
        # a message of ours lost on the line: our REP draws NAK 3, we resend, it arrives
        peer.send(b"\x04\x02\x00\x02", lose=True)
        peer.control(ControlFrame(ControlType.REP, num=peer.n))
        seen = run(peer, ref, lambda _: b"\x04\x02\x00\x02" in ref.got)
        naks = [
            rx.item
            for rx in seen
            if getattr(rx, "item", None) is not None
            and isinstance(rx.item, ControlFrame)
            and rx.item.type is ControlType.NAK
        ]
        assert naks and naks[0].subtype == NakReason.REP_RESPONSE
        # the reference's REP naming what we have: our ACK, nothing resent
        ref.link.send(b"\x12", time.monotonic())
        run(peer, ref, lambda s: delivered(s) == [b"\x12"])
        peer.hold_acks = True
        ref.link.send(b"\x12", time.monotonic())
        run(peer, ref, lambda _: ref.link.counters.reps_sent >= 1, timeout=2.0)
        peer.hold_acks = False
        run(peer, ref, lambda _: ref.link.outstanding == 0)
        assert not peer.log.duplicates  # the REP was answered by ACK, nothing resent
    finally:
        os.close(ref.fd)
        line.close()


class ClockLine:
    """A line on a clock the test moves (the timers' logic, free of the VM's pauses): what
    the station writes is kept, what the test queues is received at the next poll."""

    byte_s = 10 / 9600

    def __init__(self) -> None:
        self.t = 100.0
        self.free_at = 0.0  # the line idle
        self.written: list[bytes] = []
        self.incoming: list[Rx] = []

    def now(self) -> float:
        return self.t

    def send(self, data: bytes) -> Tx:
        self.written.append(bytes(data))
        return Tx(self.t + len(data) * self.byte_s)

    def poll(self, timeout: float) -> list[Rx]:
        self.t += timeout
        out, self.incoming = self.incoming, []
        return out


def running_peer() -> tuple[Peer, ClockLine]:
    line = ClockLine()
    peer = Peer(line, ack_delay=0.02)  # type: ignore[arg-type]
    peer.state = "running"
    line.incoming.append(Rx(DataFrame(num=1, resp=0, data=b"\x12"), line.t, line.t))
    assert [x for x in peer.poll(0.0) if isinstance(x, Delivered)]
    line.written.clear()
    return peer, line


def frames(line: ClockLine) -> list:
    return Framer().feed(b"".join(line.written))


def acks(line: ClockLine) -> list[ControlFrame]:
    return [f for f in frames(line) if isinstance(f, ControlFrame) and f.type is ControlType.ACK]


def run_until(peer: Peer, line: ClockLine, t: float) -> None:
    while line.t < t - 1e-9:
        peer.poll(min(0.001, t - line.t))


def test_an_ack_due_just_before_the_next_request_waits_for_the_request_to_carry_it():
    """LNK-11: at 9600 baud an ACK takes 8.33 ms of line, more than the 8.2 ms a cycle's
    request leaves free; an ACK falling due less than W(ACK) before the station's next
    data message is not sent (the message carries RESP); one falling due earlier is."""
    for lead_s, separate in ((0.004, False), (0.015, True)):
        peer, line = running_peer()
        t0 = line.t
        peer.data_due = t0 + 0.02 + lead_s  # the ACK falls due at t0 + 20 ms
        run_until(peer, line, peer.data_due)
        assert len(acks(line)) == int(separate), lead_s
        peer.send(b"\x12")
        run_until(peer, line, t0 + 0.2)
        assert len(acks(line)) == int(separate), lead_s  # the held one never went
        assert frames(line)[-1].resp == 1  # the request carried it


def test_no_ack_is_held_while_the_line_is_busy():
    """LNK-11 holds an ACK only for a message with nothing queued ahead of it: behind a
    frame in flight the message would carry the acknowledgement a whole message later than
    the ACK, which TIM-8's REP timer does not allow for."""
    peer, line = running_peer()
    t0 = line.t
    peer.data_due = t0 + 0.024
    line.free_at = t0 + 0.03  # a long frame still crossing
    run_until(peer, line, peer.data_due)
    assert len(acks(line)) == 1


def test_a_held_ack_still_goes_when_no_data_message_follows():
    """The hold is bounded: if the data message it waited for does not go (or the request
    was overdue already, after a stall), the ACK goes W(ACK) after it was due."""
    for due_after_s in (0.022, 0.005):
        peer, line = running_peer()
        t0 = line.t
        peer.data_due = t0 + due_after_s
        run_until(peer, line, t0 + 0.02 + 8 * line.byte_s - 0.0005)
        if due_after_s > 0.02:
            assert not acks(line)
        run_until(peer, line, t0 + 0.2)
        assert len(acks(line)) == 1
