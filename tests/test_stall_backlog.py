"""The host's time on replies a stall left with no chance (valter.stall_backlog), and
how valter.response_attribution counts it, from their descriptions: synthetic windows,
stalls and gateway times (seconds, one clock)."""

from __future__ import annotations

import pytest

from valter.response_attribution import HostTimes, Window, attribute_all
from valter.stall_backlog import StallBacklog
from valter.stall_spans import Spans

MS = 1e-3
T0 = 1000.0


def _burst_after_a_stall(read_ms: float, written_ms: tuple[float, float], due_ms: float):
    """A 4 ms cycle (due 7 ms after its boundary) after a 108 ms pause: two requests that
    came 17 and 13 ms after their due times, read together at ``read_ms`` and answered
    (CYC-9: request k + L had not come) until ``written_ms``; then the request of a cycle
    that was still answerable, ``due_ms`` before its due time, 4 ms late, with no reply."""
    t = 4 * MS
    stall = [(T0 - 110 * MS, T0 - 2 * MS)]
    windows, hosts = [], {}
    for i, late_ms in enumerate((24.0, 20.0)):
        boundary = T0 - late_ms * MS + i * 0.05 * MS
        written = T0 + written_ms[i] * MS
        windows.append(
            Window(i, boundary, T0 + 0.05 * i * MS, written + 0.02 * MS, written + 0.03 * MS,
                   boundary + 7 * MS, late_ms * MS)
        )  # fmt: skip
        hosts[i] = HostTimes(T0 - 0.1 * MS, T0 + read_ms * MS, written)
    last = T0 + 0.4 * MS
    due = last + due_ms * MS
    windows.append(Window(2, due - 7 * MS, last, None, None, due, t))
    return windows, stall, hosts


def test_a_reply_the_host_owed_to_a_stalls_hopeless_backlog_is_the_stalls_time():
    """After a stall the host answers, as CYC-9 makes it, the two requests it read that
    came after their due times (misses the stall explains), and by then the next request,
    still answerable, has passed its due time unanswered: that miss is the stall's too."""
    windows, stall, hosts = _burst_after_a_stall(0.1, (1.9, 2.9), 2.3)
    found = attribute_all(windows, stall, [], 0.0, hosts)
    assert [a.miss_cause for a in found] == ["host_stall"] * 3
    # without the stall the three requests are late for no reason the monitors saw: the
    # controller's, and the host's time on the first two excuses nothing
    found = attribute_all(windows, [], [], 0.0, hosts)
    assert [a.miss_cause for a in found] == ["controller_late"] * 3


def test_a_host_slow_on_a_stalls_backlog_is_not_excused():
    """A host that took 40 ms over each reply with no chance made those misses its own
    (the stall explains 24 and 20 ms of them): its time on them excuses nothing after."""
    windows, stall, hosts = _burst_after_a_stall(0.1, (40.0, 80.0), 2.3)
    found = attribute_all(windows, stall, [], 0.0, hosts)
    assert found[0].miss_cause == found[1].miss_cause == "gateway_reply"
    assert found[2].miss_cause == "no_reply"


def test_backlog_spans_merge_and_count_each_instant_once():
    b = StallBacklog()
    b.add(1.0, 2.0, 5.0)
    b.add(1.5, 3.0, 5.0)  # overlaps the first: one span 1-3
    b.add(0.2, 0.5, 0.1)  # out of order, capped at 0.1 s: 0.2-0.3
    b.add(4.0, 9.0, 1.0)  # capped: 4-5
    assert len(b) == 3
    assert b.unstalled(0.0, 10.0, Spans([])) == pytest.approx(0.1 + 2.0 + 1.0)
    # a stall of another CPU inside a span is not counted twice
    assert b.unstalled(0.0, 10.0, Spans([(2.5, 4.5)])) == pytest.approx(0.1 + 1.5 + 0.5)
    assert b.unstalled(1.2, 1.7, Spans([])) == pytest.approx(0.5)
