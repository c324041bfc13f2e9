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
