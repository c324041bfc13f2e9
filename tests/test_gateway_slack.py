"""The after-reply scheduler on its own (gateway/slack.py): one item per loop turn, each
queued once, budgeted items go to the back, and a failing item never stops the others."""

from __future__ import annotations

import logging
import time
from collections import deque

from gateway.slack import Slack


class Turns:
    """A stand-in for ``loop.call_soon``: callbacks run when :meth:`run` says."""

    def __init__(self) -> None:
        self.queue: deque = deque()

    def __call__(self, callback) -> None:
        self.queue.append(callback)

    def run(self) -> int:
        n = 0
        while self.queue:
            self.queue.popleft()()
            n += 1
        return n


def _noting(ran: list[str], name: str):
    """An item that notes its name in ``ran`` when it runs."""

    def item() -> None:
        ran.append(name)

    item.__name__ = name
    return item


def _parts(ran: list[str], name: str, parts: int):
    """An item of ``parts`` parts: it notes its name in ``ran`` and has more to do (True)
    until its last part."""
    done = [0]

    def item() -> bool:
        ran.append(name)
        done[0] += 1
        return done[0] < parts

    item.__name__ = name
    return item


def test_items_run_one_per_turn_in_order_and_are_queued_once():
    turns, ran = Turns(), []
    slack = Slack(turns)
    a, b = _noting(ran, "a"), _noting(ran, "b")
    slack.add(a, b)
    slack.add(a)  # already queued
    assert ran == [] and slack.pending == 2
    assert turns.run() == 2 and ran == ["a", "b"]
    assert slack.times.count == 2 and set(slack.times.longest_by_work) == {"a", "b"}


def test_an_item_with_more_to_do_goes_behind_the_others():
    turns, ran = Turns(), []
    slack = Slack(turns)
    long, short = _parts(ran, "long", 3), _noting(ran, "short")
    slack.add(long, short)
    turns.run()
    assert ran == ["long", "short", "long", "long"]


def test_a_failing_item_is_counted_logged_and_the_others_go_on(caplog):
    turns, ran = Turns(), []
    slack = Slack(turns)

    def broken() -> None:
        raise RecursionError("maximum recursion depth exceeded")

    def account() -> None:
        ran.append("account")

    with caplog.at_level(logging.ERROR, logger="gateway.slack"):
        for _ in range(50):  # every reply queues both again
            slack.add(broken, account)
            turns.run()
    assert ran == ["account"] * 50
    assert slack.errors == {"broken": 50}
    assert slack.summary()["work_errors"] == {"broken": 50}
    lines = [r for r in caplog.records if "broken" in r.getMessage()]
    assert len(lines) == 1 and lines[0].exc_info  # the first with its traceback, then quiet


def test_run_all_empties_the_queue():
    turns = Turns()
    slack = Slack(turns)
    left = [5]

    def work() -> bool:
        left[0] -= 1
        return left[0] > 0

    slack.add(work)
    slack.run_all()
    assert left == [0] and slack.pending == 0


def test_items_over_2_ms_are_kept_with_their_start_wall_and_cpu_time():
    """gateway/slack.py: the 64 longest items over 2 ms, with their start (monotonic
    ns), wall and loop-thread CPU time, in the summary's ``loop_long_slices`` in the
    order they ran."""
    loop = Turns()
    slack = Slack(loop)

    def busy() -> None:  # CPU: its CPU time is near its wall time
        end = time.thread_time_ns() + 5_000_000
        while time.thread_time_ns() < end:
            pass

    def asleep() -> None:  # waits: little CPU time
        time.sleep(0.003)

    def short() -> None:
        pass

    before = time.monotonic_ns()
    slack.add(busy, asleep, short)
    loop.run()
    long = slack.summary()["loop_long_slices"]
    assert [s["work"] for s in long] == ["busy", "asleep"]
    assert all(before <= s["start_mono_ns"] <= time.monotonic_ns() for s in long)
    assert long[0]["start_mono_ns"] < long[1]["start_mono_ns"]
    assert long[0]["cpu_ms"] >= 4.9 and long[1]["ms"] >= 2.9 and long[1]["cpu_ms"] < 1.0

    def longer() -> None:
        time.sleep(0.008)

    for _ in range(70):
        slack.add(asleep)
        loop.run()
    slack.add(longer)
    loop.run()
    long = slack.summary()["loop_long_slices"]
    assert len(long) == 64 and long[-1]["work"] == "longer" and long[-1]["ms"] >= 7.9
    assert "busy" in [s["work"] for s in long]  # longer than the 3 ms sleeps after it


def test_urgent_items_run_first_and_stay_first_while_they_have_more_to_do():
    """gateway/slack.py: urgent items (the next cycle's preparation, the cut-off's check) go
    to the front, behind earlier urgent ones, and one that returns True stays at the front:
    the preparation's two halves run back to back right after the reply."""
    turns, ran = Turns(), []
    slack = Slack(turns)
    prepare, cut = _parts(ran, "prepare", 2), _noting(ran, "cut")
    account = _parts(ran, "account", 2)
    slack.add(account)
    slack.add_urgent(prepare)
    slack.add_urgent(cut)
    slack.add_urgent(prepare)  # already urgent: stays where it is
    assert slack.pending == 3 and slack.next_name() == "prepare"
    turns.run()
    assert ran == ["prepare", "prepare", "cut", "account", "account"]


def test_an_ordinary_item_asked_for_urgently_moves_to_the_front():
    turns, ran = Turns(), []
    slack = Slack(turns)
    a, b = _noting(ran, "a"), _noting(ran, "b")
    slack.add(a, b)
    slack.add_urgent(b)
    assert slack.pending == 2
    turns.run()
    assert ran == ["b", "a"]
    slack.add(b)  # no longer urgent once it ran
    slack.add(a)
    turns.run()
    assert ran == ["b", "a", "b", "a"]
