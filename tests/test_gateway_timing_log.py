"""--timing-log and the loop's own times (gateway.timing_log), as docs/gateway.md says."""

from __future__ import annotations

import time

from gateway.timing_log import LoopTimes, TimingLog, read_timing_log


class Slack:
    """The slack's add, as gateway.slack.Slack offers it."""

    def __init__(self) -> None:
        self.added: list = []

    def add(self, *work) -> None:
        self.added += [w for w in work if w not in self.added]

    def next_name(self) -> str | None:
        return "prepare_next"


def test_each_reply_logs_when_the_loop_was_last_free_and_after_what(tmp_path):
    slack = Slack()
    times = LoopTimes(TimingLog(tmp_path / "t.jsonl"), 0.0, slack)
    times.timed("sample_tick", lambda: None)
    free = times.idle_ns
    times.run(slack, lambda: None)  # a slack item: the loop is free after it
    after_slack = times.idle_ns

    def on_data(data: bytes, read_ns: int) -> None:
        times.replied(7, read_ns, time.monotonic_ns())

    read = times.reader(on_data)
    read(b"x", time.monotonic_ns())
    assert times.idle_after == "read" and slack.added == [times.log.flush]
    times.close()
    (line,) = read_timing_log(tmp_path / "t.jsonl")
    assert line["cycle"] == 7 and line["idle_after"] == "prepare_next"
    assert free <= line["idle_ns"] == after_slack <= line["read_ns"] < line["written_ns"]


def test_the_pause_after_a_reads_replies_and_only_then(monkeypatch):
    slept: list[float] = []
    monkeypatch.setattr("gateway.timing_log.time.sleep", slept.append)
    times = LoopTimes(None, 0.0002, None)
    times.reader(lambda data, read_ns: None)(b"x", 0)  # no reply: no pause
    assert slept == []
    replies = times.reader(lambda data, read_ns: [times.replied(c, 0, 1) for c in (1, 2)])
    replies(b"xx", 0)  # two replies in one read: one pause, after both
    assert slept == [0.0002]
    normal = LoopTimes(None, 0.0, None)  # not under SCHED_FIFO: no pause
    normal.reader(lambda data, read_ns: normal.replied(3, 0, 1))(b"x", 0)
    assert slept == [0.0002]


class _Clock:
    """Monotonic ns that a test moves by hand."""

    def __init__(self) -> None:
        self.now = 10_000_000

    def __call__(self) -> int:
        return self.now


def _work(clock: _Clock, ms: float):
    def work() -> None:
        clock.now += int(ms * 1e6)

    return work


def test_one_pause_after_each_ms_of_callbacks_back_to_back(monkeypatch):
    """docs/gateway.md: under realtime_priority the loop sleeps 50 us whenever it has run
    callbacks back to back for 1 ms; a gap of 50 us between two callbacks counts as
    having slept."""
    slept: list[float] = []
    clock = _Clock()
    monkeypatch.setattr("gateway.timing_log.time.sleep", slept.append)
    times = LoopTimes(None, 0.0002, None, busy_yield_s=0.00005, clock=clock)
    slack = Slack()
    for _ in range(4):  # 4 x 0.3 ms back to back: 1.2 ms, one pause once 1 ms is passed
        times.run(slack, _work(clock, 0.3))
    assert slept == [0.00005] and times.yields == 1
    for _ in range(3):  # 0.9 ms more since the pause: none yet
        times.run(slack, _work(clock, 0.3))
    assert times.yields == 1
    times.timed("sample_tick", _work(clock, 0.2))  # a timer's callback counts too
    assert times.yields == 2
    clock.now += 60_000  # the loop slept 60 us (in its poll): a new run begins
    for _ in range(3):
        times.run(slack, _work(clock, 0.3))
    assert times.yields == 2


def test_the_pause_after_a_reply_starts_a_new_run_and_no_pause_without_fifo(monkeypatch):
    slept: list[float] = []
    clock = _Clock()
    monkeypatch.setattr("gateway.timing_log.time.sleep", slept.append)
    times = LoopTimes(None, 0.0002, None, busy_yield_s=0.00005, clock=clock)
    slack = Slack()
    times.run(slack, _work(clock, 0.9))

    def on_data(data: bytes, read_ns: int) -> None:
        clock.now += 50_000
        times.replied(1, read_ns, clock.now)

    times.reader(on_data)(b"x", 0)  # 0.95 ms of work, then the after-reply sleep
    times.run(slack, _work(clock, 0.9))  # 0.9 ms since that sleep: no busy pause
    assert slept == [0.0002] and times.yields == 0
    normal = LoopTimes(None, 0.0, None, clock=clock)  # not under SCHED_FIFO: never
    for _ in range(10):
        normal.run(slack, _work(clock, 0.5))
    assert normal.yields == 0 and slept == [0.0002]


def test_the_gateways_loop_times_pause_only_under_fifo():
    assert LoopTimes.of("", 50, None).busy_yield_s == 0.00005
    assert LoopTimes.of("", 0, None).busy_yield_s == 0.0
