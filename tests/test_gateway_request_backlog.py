"""gateway.backlog: a read of two or more requests is followed by further reads, after a
pause, while they bring bytes and for at most GATHER_LIMIT_NS, so that CYC-9 (no reply to
request k once k + L has come) sees the whole backlog before any of it is answered."""

from __future__ import annotations

import time

from gateway.backlog import GATHER_LIMIT_NS, GATHER_PAUSE_S, RequestReads, gather
from tests.test_protocol_v2_rules import deliver, host_on_link
from valter import protocol


class Script:
    """A line that has ``chunks`` waiting, one per read, then nothing; a clock that moves
    ``step_ns`` per reading."""

    def __init__(self, chunks: list[bytes], step_ns: int = 10_000) -> None:
        self.chunks, self.reads, self.pauses = list(chunks), 0, []
        self.now, self.step_ns = 0, step_ns

    def read(self) -> bytes:
        self.reads += 1
        return self.chunks.pop(0) if self.chunks else b""

    def pause(self, seconds: float) -> None:
        self.pauses.append(seconds)

    def clock(self) -> int:
        self.now += self.step_ns
        return self.now


def feed_as_requests(data: bytes, read_ns: int) -> list:
    return [protocol.CycleRequest(b) for b in data]


def test_a_read_of_one_request_is_answered_without_reading_again() -> None:
    line = Script([b"\x07"])
    out = gather([protocol.CycleRequest(5)], 123, line.read, feed_as_requests,
                 pause=line.pause, clock=line.clock)  # fmt: skip
    assert out == [([protocol.CycleRequest(5)], 123)]
    assert line.reads == 0 and line.pauses == []


def test_a_backlog_is_read_after_pauses_until_a_read_brings_nothing() -> None:
    first = [protocol.CycleRequest(5), protocol.CycleRequest(6)]
    line = Script([b"\x07\x08", b"\x09"])
    out = gather(first, 0, line.read, feed_as_requests, pause=line.pause, clock=line.clock)
    assert [[r.cycle for r in events] for events, _ in out] == [[5, 6], [7, 8], [9]]
    assert out[1][1] < out[2][1]  # each read with its own time
    assert line.reads == 3 and line.pauses == [GATHER_PAUSE_S] * 3


def test_gathering_a_line_that_never_falls_silent_stops_at_the_limit() -> None:
    first = [protocol.CycleRequest(5), protocol.CycleRequest(6)]
    line = Script([b"\x07"] * 10_000, step_ns=100_000)
    out = gather(first, 0, line.read, feed_as_requests, pause=line.pause, clock=line.clock)
    assert out[-1][1] <= GATHER_LIMIT_NS + 100_000
    assert len(out) < 20


def test_after_a_stall_only_the_replies_that_can_still_count_are_sent() -> None:  # CYC-9
    # 4 ms loop: after a VM pause the controller sent the requests of the cycles it had
    # missed back to back; the gateway read the first two, answered them (about 1 ms each,
    # cold) while the rest waited, and the one request still answerable in time missed
    host, controller = host_on_link(baud=19200)
    start = protocol.AlterStart(protocol.AlterMode.CUMULATIVE, first_cycle=5)
    deliver(controller, host, start.encode())
    lead = start.reply_lead

    def chunk(cycles: range) -> bytes:
        for k in cycles:
            controller.send(protocol.CycleRequest(k).encode(), 0.1)
        return controller.data_to_send()

    first = host.feed(chunk(range(5, 7)), 0.1)
    waiting = chunk(range(7, 11))
    line = Script([waiting])
    out = gather(first, 0, line.read, lambda data, ns: host.feed(data, 0.1 + ns / 1e9),
                 pause=line.pause, clock=line.clock)  # fmt: skip
    requests = [ev for events, _ in out for ev in events if isinstance(ev, protocol.CycleRequest)]
    assert [r.cycle for r in requests] == list(range(5, 11))
    answerable = [r.cycle for r in requests if host.refusal(r) is None]
    assert answerable == list(range(11 - lead, 11))


def test_the_loop_gathers_on_the_wall_clock_only_and_counts_what_it_gathered() -> None:
    counted: list[str] = []

    class Line:
        def __init__(self) -> None:
            self.waiting = [b"\x07"]

        def read_now(self) -> bytes:
            return self.waiting.pop(0) if self.waiting else b""

    line = Line()
    lockstep = RequestReads(feed_as_requests, lambda: line, False, counted.append)
    assert len(lockstep.of(b"\x05\x06", 1)) == 1 and line.waiting == [b"\x07"]
    wall = RequestReads(feed_as_requests, lambda: line, True, counted.append)
    now = time.monotonic_ns()  # the time of the read: gathering stops 1 ms after it
    assert [[r.cycle for r in ev] for ev, _ in wall.of(b"\x05\x06", now)] == [[5, 6], [7]]
    assert counted == ["backlog_reads"]
    assert len(wall.of(b"\x08", time.monotonic_ns())) == 1 and counted == ["backlog_reads"]
