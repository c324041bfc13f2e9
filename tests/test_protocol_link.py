"""The DDCMP link state machine: start-up, piggy-backed ACKs, recovery from dropped,
corrupted and duplicated frames, REP, window, sequence wrap, and peer restart."""

from __future__ import annotations

import random

import pytest

from valter import protocol
from valter.protocol.ddcmp import ControlFrame, ControlType, DataFrame, Framer


class Line:
    """Two links joined by a line whose faults the test chooses frame by frame."""

    def __init__(self, **kwargs: float) -> None:
        self.a, self.b = protocol.Link(**kwargs), protocol.Link(**kwargs)
        self.received: dict[str, list[bytes]] = {"a": [], "b": []}
        self.events: dict[str, list[object]] = {"a": [], "b": []}
        self.now = 0.0

    def start(self) -> None:
        self.a.start(self.now)
        self.b.start(self.now)
        self.run()
        assert self.a.running and self.b.running

    def _frames(self, link: protocol.Link) -> list[bytes]:
        framer = Framer()
        return [f.encode() for f in framer.feed(link.data_to_send())]

    def run(self, fault=None, rounds: int = 20) -> None:
        """Move frames both ways until quiet; ``fault(sender, raw) -> bytes`` may alter them."""
        for _ in range(rounds):
            moved = False
            for name, src, dst, peer in (("a", self.a, self.b, "b"), ("b", self.b, self.a, "a")):
                for raw in self._frames(src):
                    moved = True
                    line = fault(name, raw) if fault else raw
                    for ev in dst.receive(line, self.now):
                        self.events[peer].append(ev)
                        if isinstance(ev, protocol.MessageReceived):
                            self.received[peer].append(ev.payload)
            if not moved:
                return

    def advance(self, dt: float) -> None:
        self.now += dt
        for name, link in (("a", self.a), ("b", self.b)):
            self.events[name] += link.tick(self.now)


def test_startup_both_sides_and_piggybacked_ack() -> None:
    line = Line(ack_delay=0.05)
    line.start()
    assert any(isinstance(e, protocol.LinkUp) for e in line.events["a"])
    line.a.send(b"request", line.now)
    line.run()
    assert line.received["b"] == [b"request"]
    assert line.a.outstanding == 1  # B owes an ACK, waiting for data to carry it
    line.b.send(b"reply", line.now)
    line.run()
    assert line.a.outstanding == 0 and line.received["a"] == [b"reply"]
    line.advance(0.1)
    line.run()
    assert line.b.outstanding == 0  # A's standalone ACK after ack_delay


def test_send_before_running_is_refused() -> None:
    link = protocol.Link()
    with pytest.raises(protocol.LinkError, match="not running"):
        link.send(b"x", 0.0)


def test_link_up_names_the_states_a_failed_start_up_left() -> None:
    a, b = protocol.Link(), protocol.Link()
    b.start = lambda now, **_: None  # b stays halted and ignores a's STRT
    with pytest.raises(protocol.LinkError, match="left the links ISTRT and HALTED"):
        protocol.link_up(a, b)


@pytest.mark.parametrize("size", [0, 16384])
def test_a_payload_no_data_message_carries_is_refused_when_queued(size: int) -> None:
    line = Line()
    line.start()
    with pytest.raises(ValueError, match=f"payload of {size} bytes; .* 1..16383"):
        line.a.send(bytes(size), line.now)
    assert line.a.outstanding == 0 and not line.a.data_to_send()


def test_data_messages_sent_are_the_frames_ddcmp_defines() -> None:
    """The link's own encoding of a data message is DataFrame's, byte for byte (FRM-1)."""
    line = Line()
    line.start()
    line.b.send(b"first", line.now)
    line.run()
    for payload in (b"\x11" * 11, bytes(range(256)) * 2):
        line.a.send(payload, line.now)
        wire = line.a.data_to_send()
        assert wire == DataFrame(num=line.a.outstanding, resp=1, data=payload).encode()
        line.b.receive(wire, line.now)


def test_corrupted_frame_is_naked_and_retransmitted() -> None:
    line = Line(ack_delay=0.0)
    line.start()
    hits = []

    def corrupt_first_data(sender: str, raw: bytes) -> bytes:
        if sender == "a" and raw[0] == 0x81 and not hits:
            hits.append(raw)
            return raw[:-1] + bytes((raw[-1] ^ 0x55,))
        return raw

    for payload in (b"one", b"two"):
        line.a.send(payload, line.now)
    line.run(corrupt_first_data)
    assert line.received["b"] == [b"one", b"two"]
    assert line.b.counters.naks_sent == 1
    assert any(isinstance(e, protocol.Retransmitting) and e.reason == 2 for e in line.events["a"])


def test_dropped_frame_is_recovered_by_rep() -> None:
    line = Line(ack_delay=0.0, rep_timeout=0.05)
    line.start()
    dropped = []

    def drop_first_data(sender: str, raw: bytes) -> bytes:
        if sender == "a" and raw[0] == 0x81 and not dropped:
            dropped.append(raw)
            return b""
        return raw

    line.a.send(b"lost", line.now)
    line.run(drop_first_data)
    assert line.received["b"] == []
    line.advance(0.06)  # REP timer
    line.run()
    assert any(isinstance(e, protocol.RepTimeout) for e in line.events["a"])
    assert line.received["b"] == [b"lost"]
    assert line.a.outstanding == 0


def test_duplicated_frame_is_suppressed() -> None:
    line = Line(ack_delay=0.0)
    line.start()

    def duplicate_data(sender: str, raw: bytes) -> bytes:
        return raw + raw if raw[0] == 0x81 else raw

    line.a.send(b"once", line.now)
    line.run(duplicate_data)
    assert line.received["b"] == [b"once"]
    assert any(isinstance(e, protocol.DuplicateDiscarded) for e in line.events["b"])


def test_sequence_numbers_wrap_and_window_limits_outstanding() -> None:
    line = Line(ack_delay=0.0, window=3)
    line.start()
    for i in range(300):
        line.a.send(i.to_bytes(2, "big"), line.now)
        assert line.a.outstanding <= 3
        if i % 7 == 0:
            line.run()
    line.run()
    assert [int.from_bytes(p, "big") for p in line.received["b"]] == list(range(300))


def test_peer_restart_is_reported_and_link_comes_back() -> None:
    line = Line(ack_delay=0.0)
    line.start()
    line.a.send(b"before", line.now)
    line.run(lambda s, raw: b"" if raw[0] == 0x81 else raw)  # never arrives
    line.b.start(line.now)  # B power-cycles
    line.run()
    assert any(isinstance(e, protocol.LinkRestarted) and e.lost == 1 for e in line.events["a"])
    assert line.a.state is protocol.LinkState.RUNNING and line.b.state is protocol.LinkState.RUNNING
    line.a.send(b"after", line.now)
    line.run()
    assert line.received["b"] == [b"after"]


def test_rep_answered_with_nak_when_numbers_disagree() -> None:
    link, peer = protocol.Link(ack_delay=0.0), protocol.Link(ack_delay=0.0)
    protocol.link_up(link, peer)
    rep5 = ControlFrame(ControlType.REP, num=5).encode()
    link.receive(rep5, 0.0)
    reply = Framer().feed(link.data_to_send())
    assert reply[-1].type is ControlType.NAK and reply[-1].subtype == 3


def test_random_faults_never_lose_or_reorder_messages() -> None:
    rng = random.Random(7)
    line = Line(ack_delay=0.01, rep_timeout=0.05)
    line.start()

    def fault(sender: str, raw: bytes) -> bytes:
        r = rng.random()
        if r < 0.1:
            return b""
        if r < 0.2:
            i = rng.randrange(len(raw))
            return raw[:i] + bytes((raw[i] ^ 1 << rng.randrange(8),)) + raw[i + 1 :]
        if r < 0.25:
            return raw + raw
        return raw

    sent = [f"m{i}".encode() for i in range(200)]
    for i, payload in enumerate(sent):
        line.a.send(payload, line.now)  # queued by the link while its window is full
        line.run(fault)
        line.advance(0.02 if i % 3 else 0.06)
    for _ in range(100):
        line.advance(0.06)
        line.run(fault)
    assert line.received["b"] == sent


def test_repeated_old_acks_do_not_hold_off_the_rep_timer() -> None:
    """A peer that keeps acknowledging an older message every cycle (as it does while a
    lost message leaves it waiting) must not restart the REP timer, or nothing recovers."""
    line = Line(ack_delay=0.0, rep_timeout=0.05)
    line.start()
    line.a.send(b"lost", line.now)
    line.run(lambda s, raw: b"" if s == "a" and raw[0] == 0x81 else raw)
    for _ in range(3):  # B's data every 28 ms carries RESP 0, acknowledging nothing new
        line.now += 0.028
        line.b.send(b"cycle", line.now)
        line.run()
    line.advance(0.0)
    line.run()
    assert any(isinstance(e, protocol.RepTimeout) for e in line.events["a"])
    assert line.received["b"] == [b"lost"]
