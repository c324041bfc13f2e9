"""docs/emulator.md, "LNK-11 hold", as a host on the line sees it: after a pause of the
emulator at 9600 baud, the late CYCLE_REQUEST carries the acknowledgement of the last
reply and no separate ACK (8.33 ms of line) goes before it (protocols/val2-alter.md
LNK-11). Virtual time, on tests/paced_pair.py's line model."""

from __future__ import annotations

from tests.paced_pair import PacedPair
from tests.test_protocol_v2_findings import ONE
from valter.protocol.ddcmp import ControlFrame, ControlType, DataFrame, Framer


class Watched(PacedPair):
    """A PacedPair that keeps every frame the controller writes, with when it wrote it."""

    def __init__(self, *args, **kwargs) -> None:
        self.written: list[tuple[float, object]] = []
        self._framer = Framer()
        super().__init__(*args, **kwargs)

    def _write(self, direction: str, data: bytes) -> None:
        if direction == "to_host":
            self.written += [(self.now, f) for f in self._framer.feed(data)]
        super()._write(direction, data)


def test_after_a_pause_the_late_request_carries_the_ack_at_9600_baud() -> None:
    pair = Watched(ONE, 9600)
    pair.run(20)  # ALTER runs: a reply every cycle, each acknowledged by the next request
    assert pair.session.alter is not None
    woke = pair.run_late(0.010)  # past the last reply's ack_delay: its ACK is overdue
    sent = [f for t, f in pair.written if t == woke]
    assert sent and isinstance(sent[0], DataFrame), f"before the late request: {sent[:1]}"
    assert not any(isinstance(f, ControlFrame) and f.type is ControlType.ACK for f in sent)
    assert sent[0].resp == pair.session.link._r  # the request acknowledges every reply
    pair.run(5)
    assert pair.session.counters.misses <= 1  # the late cycle's own, at most
