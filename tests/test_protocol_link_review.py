"""Two link rules checked from protocols/val2-alter.md alone: a NAK whose RESP is out of
range still makes the sender retransmit what is outstanding (LNK-10 ignores the RESP,
LNK-13 retransmits), and a receiver starts in sync on a newly opened line (FRM-7)."""

from __future__ import annotations

from tests.test_protocol_link import Line
from valter.protocol.ddcmp import DataFrame, Framer, NakReason, nak
from valter.protocol.link import Link, LinkUp, Retransmitting, link_up


def test_a_nak_with_an_out_of_range_resp_still_retransmits() -> None:
    line = Line(ack_delay=0.0)
    line.start()
    line.a.send(b"one", line.now)
    line.a.data_to_send()  # lost on the line
    assert line.a.outstanding == 1
    # the peer NAKs with a RESP naming nothing outstanding (200: far ahead of A's numbers)
    events = line.a.receive(nak(200, NakReason.DATA_CRC).encode(), line.now)
    assert any(isinstance(e, Retransmitting) for e in events)
    frames = Framer().feed(line.a.data_to_send())
    assert [f.data for f in frames if isinstance(f, DataFrame)] == [b"one"]


def test_a_new_line_starts_in_sync_whatever_the_old_one_left() -> None:
    host, controller = Link(), Link()
    link_up(host, controller)
    half = DataFrame(num=1, resp=0, data=b"x" * 40).encode()[:20]
    host.receive(half, 0.0)  # the old line died in the middle of a frame
    host.start(1.0, new_line=True)  # the port was reopened
    controller.start(1.0)
    events = []
    for _ in range(3):
        events += host.receive(controller.data_to_send(), 1.0)
        controller.receive(host.data_to_send(), 1.0)
    assert any(isinstance(e, LinkUp) for e in events)
    assert host.counters.rejected == {}  # nothing of the old frame was taken as an error
