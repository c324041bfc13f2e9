"""Attribution of controller-observed response times, from valter.response_attribution's
description: synthetic windows, stalls, frames and gateway times (seconds, one clock)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from valter.response_attribution import (
    HostTimes,
    Window,
    attribute,
    attribute_all,
    late_run_starts,
    summarize,
)
from valter.stall_spans import Spans, overlap

MS = 1e-3
BYTE_9600 = 10 / 9600  # 1.04 ms a byte, 8N1
T0 = 1000.0  # the request's last byte


def window(reply_first_ms: float | None, *, late_ms: float = 0.0, request_late_ms: float = 0.0):
    """A cycle whose boundary is 20 ms before the request's last byte and whose reply is
    due 8 ms after it; the reply is 21 bytes long at 9600 baud (or ``late_ms`` late)."""
    first = None if reply_first_ms is None else T0 + reply_first_ms * MS
    last = None if first is None else first + 20 * BYTE_9600
    due = T0 + 30 * MS if not late_ms or last is None else last - late_ms * MS
    return Window(7, T0 - 20 * MS, T0, first, last, due, request_late_ms * MS)


def host(idle_ms: float, read_ms: float, written_ms: float) -> HostTimes:
    return HostTimes(T0 + idle_ms * MS, T0 + read_ms * MS, T0 + written_ms * MS)


def test_a_response_within_a_millisecond_has_no_cause():
    a = attribute(window(0.8), [], [], BYTE_9600, host(-5, 0.1, 0.5))
    assert a.cause is None and a.miss_cause is None
    assert a.response_s == pytest.approx(0.8 * MS)


def test_a_stall_as_long_as_the_excess_explains_a_slow_response():
    stall = [(T0 + 0.5 * MS, T0 + 2.6 * MS)]  # 2.1 ms of a 3 ms response: excess 2 ms
    a = attribute(window(3.0), stall, [], BYTE_9600, host(-5, 2.7, 2.9))
    assert a.cause == "host_stall" and a.stalled_s == pytest.approx(2.1 * MS)


def test_a_short_stall_does_not_explain_a_slow_reply_path():
    stall = [(T0 + 0.5 * MS, T0 + 1.0 * MS)]  # 0.5 ms: less than the 2 ms excess
    a = attribute(window(3.0), stall, [], BYTE_9600, host(-5, 0.2, 2.8))
    assert a.cause == "gateway_reply"
    assert a.parts["gateway_reply"] == pytest.approx(2.6 * MS)


def test_a_request_that_came_while_the_loop_was_busy():
    busy = HostTimes(T0 + 2.0 * MS, T0 + 2.1 * MS, T0 + 2.3 * MS, "prepare_next")
    a = attribute(window(2.6), [], [], BYTE_9600, busy)
    assert a.cause == "gateway_busy" and a.busy_with == "prepare_next"
    assert summarize([a]).busy_with == {"prepare_next": 1}
    assert a.parts["gateway_busy"] == pytest.approx(2.0 * MS)
    assert a.parts["gateway_wake"] == pytest.approx(0.1 * MS)


def test_a_loop_that_woke_late_while_idle():
    a = attribute(window(3.5), [], [], BYTE_9600, host(-3.0, 3.0, 3.2))
    assert a.cause == "gateway_wake" and a.parts["gateway_busy"] == 0.0
    assert a.parts["gateway_wake"] == pytest.approx(3.0 * MS)


def test_an_ack_queued_ahead_of_the_reply_on_the_paced_line():
    # the gateway wrote an ACK (8 bytes) just before its reply: the controller stamps the
    # ACK's bytes one byte time apart, and the reply's first byte one after the ACK's last
    ack_first = T0 + 0.3 * MS
    ack = (ack_first, ack_first + 7 * BYTE_9600, "ACK")
    reply_first_ms = (ack[1] + BYTE_9600 - T0) / MS
    earlier = (T0 - 15 * MS, T0 - 10 * MS)  # long over: not ahead
    a = attribute(window(reply_first_ms), [], [earlier, ack], BYTE_9600, host(-5, 0.2, 0.3))
    assert a.cause == "frame_ahead" and a.behind == "ACK"
    assert summarize([a]).behind == {"ACK": 1}
    assert a.parts["frame_ahead"] == pytest.approx(reply_first_ms * MS - 0.3 * MS)
    assert a.parts["controller_read"] == pytest.approx(0.0, abs=1e-9)


def test_back_to_back_frames_ahead_count_from_the_first():
    f1 = (T0 + 0.1 * MS, T0 + 0.1 * MS + 7 * BYTE_9600)
    f2 = (f1[1] + BYTE_9600, f1[1] + 8 * BYTE_9600)
    reply_first = f2[1] + BYTE_9600
    w = window((reply_first - T0) / MS)
    a = attribute(w, [], [f1, f2], BYTE_9600, None)
    # without gateway times: from the request's last byte (f1 started before it)
    assert a.parts["frame_ahead"] == pytest.approx(reply_first - T0)
    assert a.cause == "frame_ahead" and set(a.parts) == {"frame_ahead", "host"}


def test_an_unpaced_line_has_no_frame_ahead():
    f = (T0 + 0.5 * MS, T0 + 1.9 * MS)
    a = attribute(window(1.9), [], [f], 0.0, None)
    assert a.parts["frame_ahead"] == 0.0 and a.cause == "host"


def test_a_controller_that_read_late():
    a = attribute(window(4.0), [], [], BYTE_9600, host(-5, 0.1, 0.4))
    assert a.cause == "controller_read"
    assert a.parts["controller_read"] == pytest.approx(3.6 * MS)


def test_the_parts_add_up_to_the_window():
    ack = (T0 + 0.5 * MS, T0 + 0.5 * MS + 7 * BYTE_9600)
    w = window((ack[1] + BYTE_9600 - T0) / MS)
    a = attribute(w, [], [ack], BYTE_9600, host(0.3, 0.45, 0.9))
    assert sum(a.parts.values()) == pytest.approx(w.reply_first - w.request_last)


def test_misses_by_cause():
    # 3 ms late, a 4 ms stall before the request's last byte was on the line: it does not
    # explain the host's miss (the host could not have started), the largest part does
    before = [(T0 - 24 * MS, T0 - 20 * MS)]
    a = attribute(window(0.5, late_ms=3.0), before, [], BYTE_9600, host(-5, 0.1, 0.3))
    assert a.miss_cause not in (None, "host_stall") and a.cause is None  # fast first byte
    # 3 ms late with 4 ms of stall after the reply was written, while it crossed: host
    after = [(T0 + 5 * MS, T0 + 9 * MS)]
    a = attribute(window(0.5, late_ms=3.0), after, [], BYTE_9600, host(-5, 0.1, 0.3))
    assert a.miss_cause == "host_stall"
    # the controller's own request 3 ms later than planned
    a = attribute(window(0.5, late_ms=3.0, request_late_ms=3.0), [], [], BYTE_9600)
    assert a.miss_cause == "controller_late"
    # neither: the largest part of the window
    a = attribute(window(6.0, late_ms=1.0), [], [], BYTE_9600, host(-5, 0.1, 5.5))
    assert a.miss_cause == "gateway_reply" and a.cause == "gateway_reply"
    # no reply at all
    assert attribute(window(None), [], [], BYTE_9600).miss_cause == "no_reply"
    # a missing reply: a 4 ms stall of the 30 ms to the due time left the host 26 ms to
    # answer in, so it does not explain it; a stall of all but 0.5 ms of them does
    gap = [(T0 + 5 * MS, T0 + 9 * MS)]
    assert attribute(window(None), gap, [], BYTE_9600).miss_cause == "no_reply"
    whole = [(T0 + 0.5 * MS, T0 + 31 * MS)]
    assert attribute(window(None), whole, [], BYTE_9600).miss_cause == "host_stall"


def test_a_request_a_stall_of_the_controller_made_late_is_a_host_stall_miss():
    """A request that went out late because the controller itself stalled: its lateness,
    covered by the stall, is the machine's, not the controller's."""
    stall = [(T0 - 18 * MS, T0 - 5 * MS)]  # 13 ms, after the boundary (T0 - 20 ms)
    a = attribute(window(0.5, late_ms=3.0, request_late_ms=12.0), stall, [], BYTE_9600)
    assert a.miss_cause == "host_stall"
    # a 1 ms stall covers 1 of the 12 ms, less than the reply's 3 ms lateness: the rest
    # is the controller's own
    short = [(T0 - 18 * MS, T0 - 17 * MS)]
    a = attribute(window(0.5, late_ms=3.0, request_late_ms=12.0), short, [], BYTE_9600)
    assert a.miss_cause == "controller_late"


def test_requests_queued_behind_a_stalled_one_are_late_because_of_that_stall():
    """After a stall the controller's next requests queue behind the late one on the
    paced line (no stall in their own windows): each is traced back, through the run of
    late requests, to the stall that began it. A request after an on-time one is not."""
    t, byte = 0.028, BYTE_9600
    wire = 19 * byte
    stall = (T0 - 7 * MS, T0 + 27 * MS)  # 34 ms, from 7 ms before boundary 0
    lates = [27.6 * MS, 19.4 * MS, 11.2 * MS, 0.0, 3.0 * MS]
    windows = []
    for k, late in enumerate(lates):
        boundary = T0 + k * t
        last = boundary + wire + late
        first = last + 0.3 * MS
        # the reply lands 1 ms after its due time, as a reply 1 ms short of its budget would
        windows.append(Window(k, boundary, last, first, first + 21 * byte, first + 20 * byte, late))
    assert late_run_starts([w.boundary for w in windows], lates) == [
        T0, T0, T0, T0 + 3 * t, T0 + 4 * t,
    ]  # fmt: skip
    found = attribute_all(windows, [stall], [], byte)
    assert [a.miss_cause for a in found[:3]] == ["host_stall"] * 3
    assert found[4].miss_cause == "controller_late"  # its run began after the stall


def test_a_stall_of_the_cpu_the_host_is_pinned_to_excuses_it_while_it_ran():
    """The request came while the gateway's loop was busy for 6 ms, 5.7 of them with its own
    CPU taken away: with the host pinned to that CPU the miss is the stall's; with the
    stall known only as some CPU's (not pinned), the time is the host's own."""
    busy = HostTimes(T0 + 6.0 * MS, T0 + 6.1 * MS, T0 + 6.3 * MS, "drain")
    stall = [(T0 + 0.2 * MS, T0 + 5.9 * MS)]
    w = window(6.5, late_ms=3.0)
    assert attribute(w, stall, [], BYTE_9600, busy).miss_cause == "gateway_busy"
    pinned = attribute(w, stall, [], BYTE_9600, busy, own_cpu=Spans(stall))
    assert pinned.miss_cause == "host_stall" and pinned.cause == "host_stall"
    found = attribute_all([w], stall, [], BYTE_9600, {0: busy}, own_cpu_stalls=stall)
    assert found[0].miss_cause == "host_stall"


def test_a_reply_queued_behind_a_reply_a_stall_made_late_is_the_stalls_too():
    """At 9600 baud replies (21 bytes) are longer than requests (19): replies to a backlog
    of requests queue behind one another. A miss waiting behind the previous cycle's
    reply, itself put down to a stall, is the stall's when the wait covers its lateness;
    behind a reply late for no stall it keeps its own cause."""
    byte = BYTE_9600
    first0 = T0 + 0.5 * MS
    last0 = first0 + 20 * byte
    w0 = Window(1, T0 - 20 * MS, T0, first0, last0, last0 - 4 * MS)  # 4 ms late
    t1 = last0 - 10 * MS  # the next request's last byte, while reply 0 still crossed
    first1 = last0 + byte  # queued right behind it
    w1 = Window(2, t1 - 20 * MS, t1, first1, first1 + 20 * byte, first1 + 20 * byte - 5 * MS)
    frames = [(first0, last0, "AlterData")]
    hosts = {0: host(-5, 0.1, 0.3), 1: HostTimes(t1 - 5 * MS, t1 + 0.1 * MS, t1 + 0.3 * MS)}
    stall = [(T0 + 1 * MS, T0 + 6 * MS)]  # while reply 0 was written and crossing
    found = attribute_all([w0, w1], stall, frames, byte, hosts)
    assert [a.miss_cause for a in found] == ["host_stall", "host_stall"]
    assert found[1].behind == "AlterData"
    found = attribute_all([w0, w1], [], frames, byte, hosts)
    assert found[1].miss_cause == "frame_ahead"


def test_a_reply_in_a_busy_stretch_a_stalls_miss_began_is_the_stalls_too():
    """The stall's miss, then a REP the late acknowledgement drew, then the next reply, all
    back to back on the line: the line was never free since the stall's miss, so the
    next miss is the stall's too when the wait covers its lateness. After the line was
    free for a while, a later miss keeps its own cause."""
    byte = BYTE_9600
    first0 = T0 + 0.5 * MS
    last0 = first0 + 20 * byte
    w0 = Window(1, T0 - 20 * MS, T0, first0, last0, last0 - 4 * MS)  # 4 ms late
    rep_first = last0 + byte
    rep_last = rep_first + 7 * byte  # an 8-byte REP right behind reply 0
    t1 = last0 - 10 * MS
    first1 = rep_last + byte  # reply 1 behind the REP
    w1 = Window(2, t1 - 20 * MS, t1, first1, first1 + 20 * byte, first1 + 20 * byte - 5 * MS)
    first2 = first1 + 20 * byte + 30 * MS  # the line free for 30 ms first
    w2 = Window(3, first2 - 25 * MS, first2 - 5 * MS, first2, first2 + 20 * byte, first2)
    frames = [
        (first0, last0, "AlterData"), (rep_first, rep_last, "REP"),
        (first1, first1 + 20 * byte, "AlterData"),
    ]  # fmt: skip
    hosts = {
        0: host(-5, 0.1, 0.3),
        1: HostTimes(t1 - 5 * MS, t1 + 0.1 * MS, t1 + 0.3 * MS),
        2: HostTimes(first2 - 6 * MS, first2 - 4.9 * MS, first2 - 0.2 * MS),
    }
    stall = [(T0 + 1 * MS, T0 + 6 * MS)]  # while reply 0 was written and crossing
    found = attribute_all([w0, w1, w2], stall, frames, byte, hosts)
    assert [a.miss_cause for a in found[:2]] == ["host_stall", "host_stall"]
    assert found[1].behind == "REP"
    assert found[2].miss_cause not in (None, "host_stall")  # 20 bytes late, its own
    found = attribute_all([w0, w1, w2], [], frames, byte, hosts)
    assert found[1].miss_cause == "frame_ahead"


def test_a_stall_while_the_gateway_ran_never_excuses_it():
    """The reviewer's case: the loop busy for 1 ms, then reading and replying inside a
    stall of another CPU; the gateway made progress, so the time is its own."""
    busy = HostTimes(T0 + 1.0 * MS, T0 + 1.05 * MS, T0 + 1.15 * MS, "flush_if_due")
    stall = [(T0 + 0.95 * MS, T0 + 1.2 * MS)]
    a = attribute(window(1.2), stall, [], BYTE_9600, busy)
    assert a.cause == "gateway_busy"


def test_overlap_counts_each_instant_once():
    spans = [(0.0, 2.0), (1.0, 3.0), (5.0, 6.0)]
    assert overlap(spans, 0.5, 5.5) == pytest.approx(3.0)
    assert overlap(spans, 3.0, 5.0) == 0.0
    fast = Spans(reversed(spans))  # merged once, in any order
    for t0, t1 in [(0.5, 5.5), (3.0, 5.0), (2.5, 5.2), (-1.0, 0.5), (5.9, 9.0)]:
        assert fast.overlap(t0, t1) == pytest.approx(overlap(spans, t0, t1))


@given(
    st.lists(st.tuples(st.floats(0, 100), st.floats(0, 10)), max_size=40),
    st.floats(-5, 110),
    st.floats(0, 60),
)
def test_indexed_spans_give_what_the_walk_gives(raw, t0, width):
    spans = sorted((a, a + d) for a, d in raw)
    got = Spans(spans).overlap(t0, t0 + width)
    assert got == pytest.approx(overlap(spans, t0, t0 + width), abs=1e-9)


def test_summary_over_all_cycles_and_over_those_no_stall_overlapped():
    windows = [window(0.5) for _ in range(98)] + [window(3.0), window(4.0)]
    stalls = []  # one stall over the 3 ms response only
    hosts = {i: host(-5, 0.1, 0.3) for i in range(100)}
    # shift the 99th cycle in time so that a stall can overlap it alone
    windows[98] = Window(98, T0 + 1.0 - 20 * MS, T0 + 1.0, T0 + 1.003, T0 + 1.0242, T0 + 1.03)
    hosts[98] = HostTimes(T0 + 0.995, T0 + 1.0001, T0 + 1.0003)
    stalls.append((T0 + 1.0005, T0 + 1.0029))
    found = attribute_all(windows, stalls, [], BYTE_9600, hosts)
    s = summarize(found)
    assert s.cycles == 100 and s.unstalled == 99
    assert s.all_ms["max"] == pytest.approx(4.0) and s.unstalled_ms["max"] == pytest.approx(4.0)
    assert s.all_ms["p50"] == pytest.approx(0.5)
    assert s.over_limit == {"host_stall": 1, "controller_read": 1}
    assert s.misses == {}
    assert s.parts_ms["gateway_reply"]["p50"] == pytest.approx(0.2)


def test_the_suites_stalled_time_counts_a_pause_seen_on_every_cpu_once():
    """valter.conformance's verdicts excuse a miss by the stalled time in its window; a VM
    pause that both CPUs' monitors saw is one pause, not twice its length, while the run
    goes on and in the judging after it (the stalls indexed once)."""
    from types import SimpleNamespace

    from valter.conformance.stall_queries import StallQueries
    from valter.stall import Stall

    ns = 1_000_000
    both = [Stall(10 * ns, 30 * ns, 0), Stall(11 * ns, 31 * ns, 1)]
    monitors = SimpleNamespace(stalls_between=lambda lo, hi: both, stalls=lambda: both)
    suite = SimpleNamespace(stalls=monitors, _indexed=None)
    assert StallQueries.stall_time(suite, 0.0, 0.1) == pytest.approx(0.021)  # type: ignore[arg-type]
    with StallQueries.stalls_indexed(suite):  # type: ignore[arg-type]
        assert suite._indexed is not None
        assert StallQueries.stall_time(suite, 0.0, 0.1) == pytest.approx(0.021)  # type: ignore[arg-type]
        assert StallQueries.stall_time(suite, 0.02, 0.1) == pytest.approx(0.011)  # type: ignore[arg-type]
    assert suite._indexed is None


@given(
    st.lists(
        st.tuples(st.integers(0, 10**9), st.integers(1, 10**8), st.integers(0, 1)), max_size=30
    ),
    st.integers(0, 10**9),
    st.integers(0, 2 * 10**8),
    st.booleans(),
)
def test_the_indexed_stalled_query_answers_as_the_scan(raw, t0_ns, width_ns, on_edge):
    """After a run the suite asks whether a window saw a stall from the index: the answer
    of :meth:`valter.stall.Stall.overlaps` on the monitor's ns (a stall that only touches
    the window is not in it), as the scan gives it where seconds convert to ns exactly."""
    from types import SimpleNamespace

    from valter.conformance.stall_queries import StallQueries
    from valter.stall import Stall

    stalls = [Stall(a, a + d, cpu) for a, d, cpu in raw]
    if on_edge and stalls:  # the window starts where a stall ends
        t0_ns = stalls[0].end_ns
    t0, t1 = t0_ns / 1e9, (t0_ns + width_ns) / 1e9
    monitors = SimpleNamespace(
        stalls_between=lambda lo, hi: [s for s in stalls if s.overlaps(lo, hi)],
        stalls=lambda: stalls,
    )
    suite = SimpleNamespace(stalls=monitors, _indexed=None)
    exact = any(s.overlaps(t0_ns, t0_ns + width_ns) for s in stalls)
    if (int(t0 * 1e9), int(t1 * 1e9)) == (t0_ns, t0_ns + width_ns):
        assert StallQueries.stalled(suite, t0, t1) == exact  # type: ignore[arg-type]
    with StallQueries.stalls_indexed(suite):  # type: ignore[arg-type]
        assert StallQueries.stalled(suite, t0, t1) == exact  # type: ignore[arg-type]
