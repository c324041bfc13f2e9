"""Where a controller-observed response time goes: each slow response or miss, one cause.

The controller's window of a cycle is [the request's last byte on the line, the reply's
first byte on the line] (protocols/val2-alter.md TIM-1; ``time.monotonic`` seconds, the
clock all processes of the host share). When the host under test also reports its own
times for the cycle (:class:`HostTimes`: valter-gateway's ``--timing-log``), the window
splits into disjoint parts that add up to it:

- ``gateway_busy``: the request's last byte came while the gateway's loop was running a
  callback (its previous slice): from that byte to the end of the callback;
- ``gateway_wake``: from then (or the byte, if the loop was idle) to the read: the pty's
  hand-over and the loop thread's wake-up (scheduler, GIL);
- ``gateway_reply``: from the read to the reply written (decode, correction, encode);
- ``frame_ahead``: the reply's first byte waited on the paced line behind frames the host
  sent before it (an ACK, an earlier reply still crossing): from the reply written (or
  the start of those frames, if later) to its first byte;
- ``controller_read``: the rest, from the reply written to its first byte read: the
  pty's hand-over and the controller's own wake-up (its lateness).

Without host times (a third-party host) the parts are ``frame_ahead`` and ``host`` (the
rest). A response longer than ``limit_s`` (1 ms: issue 9's aim), and every miss, gets
one cause, the first that applies:

1. ``host_stall``: the stall monitors (:mod:`valter.stall`, every CPU) were stalled, in
   the parts of the window where the host was waiting to run, for at least the response's
   excess over the limit: without the stall it would have been in time. Where the host
   was waiting to run: with host times, only while it was to wake and read the request
   (``gateway_wake``) and after its reply was written (``frame_ahead``,
   ``controller_read``); a stall while its loop was running (``gateway_busy``,
   ``gateway_reply``) does not excuse it (it made progress: the time is its own), unless
   it was the stall of a CPU the host is pinned to (``own_cpu_stalls``: that CPU was
   taken away while the host ran on it, under monitors of higher priority). Without
   host times, the whole window. For a miss, the same stalled time up to the reply's last
   byte at least its lateness; for a missing reply, stalled time from the request to the
   due time that left the host less than the limit to answer in. Limit: the spans are the
   union over all CPUs, so a stall of a CPU the host was not on still counts.
   The controller's own stalls count too, for the part of its request's lateness they
   cover: the stalled time from :data:`LOOKBACK_S` before the boundary of the first
   cycle of the run of late requests that ends at this one (:func:`late_run_starts`: a
   request queued behind the controller's earlier late frames is late because they were)
   to the request's last byte.
   A miss whose reply waited on the line in one busy stretch (frames back to back) that
   holds the reply of an earlier miss put down to a stall is one too, when the stalls
   and that wait cover its lateness: at 9600 baud a reply (21.9 ms) is longer than a
   request (19.8 ms), so the replies to a backlog of requests drained after a stall
   queue behind one another, and the REPs and ACKs that the late acknowledgements draw
   join the same stretch (the line was never free since the stall's miss).
   The time the host spent in the window on replies a stall left with no chance counts
   as stalled too (:mod:`valter.stall_backlog`): after a stall the controller sends the
   requests of the cycles it missed back to back, CYC-9 makes the host answer each one it
   reads before the request L cycles later, and those that came after their due time
   (less the limit) delay the replies behind them that could still be on time.
2. ``controller_late`` (misses only): the controller sent its request more than
   :data:`REQUEST_SLACK_S` after it planned to, by more than its stalls explain.
3. otherwise the largest part of the window (for a missing reply: ``no_reply``).

Stall spans are (start, end) pairs in seconds; a frame is (first, last[, kind]): the line
times of its first and last byte (valter.conformance.line.Rx) and optionally what it was
(``ACK``, ``ALTER_DATA``, ...), which the summary counts for ``frame_ahead``.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from valter.stall_backlog import StallBacklog
from valter.stall_spans import Spans

#: a response longer than this (s) gets a cause (issue 9: p99 at or below 1 ms)
LIMIT_S = 0.001
#: the controller's own request later than this (s): a miss is "controller_late"
REQUEST_SLACK_S = 0.002
#: a request later than this (s) continues a run of late requests (:func:`late_run_starts`)
RUN_LATE_S = 0.0005
#: how long before a run's first boundary (s) a stall can have delayed its request (the
#: controller's wake-up for the boundary; valter.conformance.controller_verdicts too)
LOOKBACK_S = 0.005
#: two frames are back to back on the line when the second's first byte is stamped
#: within this (s) of one byte time after the first's last byte
CHAIN_TOLERANCE_S = 1e-6

HOST_PARTS = ("gateway_busy", "gateway_wake", "gateway_reply", "frame_ahead", "controller_read")
CAUSES = ("host_stall", "controller_late", *HOST_PARTS, "host", "no_reply")


@dataclass(frozen=True, slots=True)
class Window:
    """One cycle as the controller saw it (s, monotonic). ``reply_first``/``reply_last``
    None: no reply came. ``due``: the latest time the reply's last byte may arrive.
    ``request_late_s``: how much later than planned the request's last byte went out."""

    cycle: int
    boundary: float
    request_last: float
    reply_first: float | None
    reply_last: float | None
    due: float
    request_late_s: float = 0.0

    @property
    def miss(self) -> bool:
        return self.reply_last is None or self.reply_last > self.due


@dataclass(frozen=True, slots=True)
class HostTimes:
    """The host's own times of a cycle (s, monotonic): when its loop last finished a
    callback before the read (``idle``; ``idle_after``: which callback), the read of the
    request's last byte, the reply written."""

    idle: float
    read: float
    written: float
    idle_after: str = ""


@dataclass(frozen=True, slots=True)
class Attribution:
    """One cycle: response (s, None without a reply), stalled time in its window (s), its
    parts (s), the cause of a response over the limit (else None) and of a miss (else
    None)."""

    cycle: int
    response_s: float | None
    stalled_s: float
    parts: dict[str, float]
    cause: str | None
    miss_cause: str | None
    busy_with: str = ""
    behind: str = ""  # the kind of the frame the reply waited behind, if any


def back_to_back(last: float, first: float, byte_s: float) -> bool:
    """Whether a frame whose first byte is stamped ``first`` follows, on the paced line, one
    whose last byte is stamped ``last`` without a gap (s; ``byte_s``: one byte's time)."""
    return abs(last + byte_s - first) <= CHAIN_TOLERANCE_S


def run_before(
    frames: Sequence[tuple], lasts: Sequence[float], first: float, byte_s: float
) -> tuple[int, float] | None:
    """The frames back to back on the line right before a frame whose first byte is
    stamped ``first``: the index of the last of them and the first byte time of the
    first (s); None when that frame did not queue behind another (or ``byte_s`` is 0).
    ``lasts``: the frames' last-byte times, sorted (``frames`` in the same order)."""
    if byte_s <= 0:
        return None
    i = bisect.bisect_left(lasts, first - CHAIN_TOLERANCE_S) - 1
    if i < 0 or not back_to_back(lasts[i], first, byte_s):
        return None
    last = i
    while i > 0 and back_to_back(lasts[i - 1], frames[i][0], byte_s):
        i -= 1
    return last, frames[i][0]


def frame_ahead(
    frames: Sequence[tuple], lasts: Sequence[float], reply_first: float, byte_s: float,
    free_from: float,
) -> tuple[float, str]:  # fmt: skip
    """How long (s) the reply's first byte waited on the line behind earlier frames: the
    frames back to back before it, from ``free_from`` (when the reply could have gone) or
    the first of them, whichever is later; and the kind of the frame just before it (a
    frame's optional third item, e.g. ``ACK``). ``lasts``: the frames' last-byte times,
    sorted (``frames`` in the same order). (0, "") on an unpaced line (``byte_s`` 0)."""
    run = run_before(frames, lasts, reply_first, byte_s)
    if run is None:
        return 0.0, ""
    last, start = run
    kind = str(frames[last][2]) if len(frames[last]) > 2 else ""
    return max(0.0, reply_first - max(free_from, start - byte_s)), kind


def parts_of(w: Window, host: HostTimes | None, ahead_s: float) -> dict[str, float]:
    """The disjoint parts (s) of ``w``'s response window (module docstring)."""
    assert w.reply_first is not None
    response = w.reply_first - w.request_last
    if host is None:
        ahead = min(ahead_s, response)
        return {"frame_ahead": ahead, "host": max(0.0, response - ahead)}
    busy = min(max(0.0, host.idle - w.request_last), max(0.0, host.read - w.request_last))
    wake = max(0.0, host.read - w.request_last - busy)
    reply = max(0.0, host.written - host.read)
    after = max(0.0, w.reply_first - max(host.written, w.request_last))
    ahead = min(ahead_s, after)
    return {
        "gateway_busy": busy,
        "gateway_wake": wake,
        "gateway_reply": reply,
        "frame_ahead": ahead,
        "controller_read": after - ahead,
    }


def waiting_stalled(
    stalls: Spans, w: Window, host: HostTimes | None, end: float, own_cpu: Spans | None = None
) -> float:
    """Stalled time (s) from the request's last byte to ``end`` in the parts where the host
    was waiting to run, and (``own_cpu``: the stalls of the CPUs the host is pinned to)
    where it ran (module docstring, cause 1)."""
    if host is None:
        return stalls.overlap(w.request_last, end)
    wake_from = max(w.request_last, host.idle)
    wake = stalls.overlap(wake_from, host.read) if host.read > wake_from else 0.0
    after = max(host.written, w.request_last)
    total = wake + (stalls.overlap(after, end) if end > after else 0.0)
    if own_cpu is not None:
        busy_to = min(max(host.idle, w.request_last), host.read)
        total += own_cpu.overlap(w.request_last, busy_to) if busy_to > w.request_last else 0.0
        total += own_cpu.overlap(host.read, min(host.written, end)) if end > host.read else 0.0
    return total


def late_run_starts(boundaries: Sequence[float], request_lates: Sequence[float]) -> list[float]:
    """For each cycle (in order), the boundary (s) of the first cycle of the run of
    consecutive cycles whose requests went out more than :data:`RUN_LATE_S` late that
    ends at it; its own boundary when its request was on time."""
    out: list[float] = []
    start: float | None = None
    for boundary, late in zip(boundaries, request_lates, strict=True):
        start = (boundary if start is None else start) if late > RUN_LATE_S else None
        out.append(boundary if start is None else start)
    return out


def attribute(
    w: Window,
    stalls: Spans | Sequence[tuple[float, float]],
    frames: Sequence[tuple],
    byte_s: float,
    host: HostTimes | None = None,
    limit_s: float = LIMIT_S,
    *,
    lasts: Sequence[float] | None = None,
    run_start: float | None = None,
    own_cpu: Spans | None = None,
    behind_stalled_reply: bool = False,
    backlog: StallBacklog | None = None,
) -> Attribution:
    """Attribute one cycle (module docstring). ``stalls``: stall spans; ``frames``
    every frame the controller received, sorted by last byte (``lasts``: their last-byte
    times, computed if not given); ``run_start``: :func:`late_run_starts`'s value for the
    cycle (default: its own boundary); ``own_cpu``: the stalls of the CPUs the host is
    pinned to; ``behind_stalled_reply``: the reply queued in a busy stretch of the line
    that holds the reply of a miss put down to a stall; ``backlog``: the host's time on
    replies a stall left with no chance (:mod:`valter.stall_backlog`)."""
    lasts = [f[1] for f in frames] if lasts is None else lasts
    if not isinstance(stalls, Spans):
        stalls = Spans(stalls)
    start = (w.boundary if run_start is None else run_start) - LOOKBACK_S
    own = min(w.request_late_s, stalls.overlap(start, w.request_last))
    controller_late = w.request_late_s - own > REQUEST_SLACK_S

    def queued(end: float) -> float:  # the host was busy with the stall's backlog
        return 0.0 if backlog is None else backlog.unstalled(w.request_last, end, stalls)

    if w.reply_first is None:
        stalled = stalls.overlap(w.request_last, w.due) + queued(w.due)
        cause = (
            "host_stall"
            if stalled >= (w.due - w.request_last) - limit_s
            else "controller_late"
            if controller_late
            else "no_reply"
        )
        return Attribution(w.cycle, None, stalled, {}, None, cause)
    response = w.reply_first - w.request_last
    stalled = stalls.overlap(w.request_last, w.reply_first)
    free_from = host.written if host is not None else w.request_last
    ahead, ahead_kind = frame_ahead(frames, lasts, w.reply_first, byte_s, free_from)
    parts = parts_of(w, host, ahead)
    largest = max(parts, key=parts.__getitem__)
    cause = miss_cause = None
    if response > limit_s:
        excused = waiting_stalled(stalls, w, host, w.reply_first, own_cpu)
        excused += queued(w.reply_first)
        cause = "host_stall" if excused >= response - limit_s else largest
    if w.miss:
        assert w.reply_last is not None
        late = w.reply_last - w.due
        stalled_for = waiting_stalled(stalls, w, host, w.reply_last, own_cpu) + own
        stalled_for += queued(w.reply_last)
        if behind_stalled_reply and ahead_kind:
            stalled_for += parts["frame_ahead"]
        if stalled_for >= late:
            miss_cause = "host_stall"
        elif controller_late:
            miss_cause = "controller_late"
        else:
            miss_cause = largest
    busy_with = host.idle_after if host is not None and parts.get("gateway_busy") else ""
    return Attribution(w.cycle, response, stalled, parts, cause, miss_cause, busy_with, ahead_kind)


def attribute_all(
    windows: Iterable[Window],
    stalls: Iterable[tuple[float, float]],
    frames: Iterable[tuple],
    byte_s: float,
    host: dict[int, HostTimes] | None = None,
    limit_s: float = LIMIT_S,
    own_cpu_stalls: Iterable[tuple[float, float]] | None = None,
) -> list[Attribution]:
    """:func:`attribute` for every window, in order; ``host`` maps a window's index in
    ``windows`` to the host's times of that cycle (missing: unknown); ``own_cpu_stalls``:
    the stalls of the CPUs the host is pinned to (None: not pinned)."""
    stall_spans = Spans(stalls)
    own_cpu = None if own_cpu_stalls is None else Spans(own_cpu_stalls)
    frame_spans = sorted(frames, key=lambda f: f[1])
    lasts = [f[1] for f in frame_spans]
    windows = list(windows)
    starts = late_run_starts([w.boundary for w in windows], [w.request_late_s for w in windows])
    out: list[Attribution] = []
    stalled_reply = float("-inf")  # first byte of the latest reply of a stall's miss
    backlog = StallBacklog()
    for i, w in enumerate(windows):
        times = None if host is None else host.get(i)
        run = (
            None if w.reply_first is None else run_before(frame_spans, lasts, w.reply_first, byte_s)
        )
        behind = run is not None and run[1] <= stalled_reply + CHAIN_TOLERANCE_S
        found = attribute(
            w, stall_spans, frame_spans, byte_s, times, limit_s, lasts=lasts,
            run_start=starts[i], own_cpu=own_cpu, behind_stalled_reply=behind,
            backlog=backlog,
        )  # fmt: skip
        if found.miss_cause == "host_stall" and w.reply_first is not None:
            stalled_reply = w.reply_first
            if times is not None and w.request_last > w.due - limit_s:
                backlog.add(times.read, times.written, w.due - w.boundary)
        out.append(found)
    return out


@dataclass
class Summary:
    """Percentiles (ms) of the responses over all cycles and over the cycles no stall
    overlapped (their counts), and the causes of the responses over the limit (misses
    included) and, apart, of the misses; of the responses over the limit put down to
    ``gateway_busy``, what the loop was busy with (:attr:`HostTimes.idle_after`), and of
    those put down to ``frame_ahead``, the kind of frame they waited behind."""

    all_ms: dict[str, float | None]
    unstalled_ms: dict[str, float | None]
    cycles: int
    unstalled: int
    over_limit: dict[str, int] = field(default_factory=dict)
    misses: dict[str, int] = field(default_factory=dict)
    #: percentiles (ms) of each part over the answered cycles
    parts_ms: dict[str, dict[str, float | None]] = field(default_factory=dict)
    busy_with: dict[str, int] = field(default_factory=dict)
    behind: dict[str, int] = field(default_factory=dict)


def percentiles_ms(seconds: Sequence[float]) -> dict[str, float | None]:
    """p50, p99, p99.9 and max of ``seconds``, in ms (None when empty)."""
    if not seconds:
        return {"p50": None, "p99": None, "p999": None, "max": None}
    a = np.asarray(seconds) * 1e3
    p50, p99, p999 = np.percentile(a, [50, 99, 99.9])
    return {"p50": float(p50), "p99": float(p99), "p999": float(p999), "max": float(a.max())}


def summarize(attributions: Sequence[Attribution]) -> Summary:
    """The table row's figures of :func:`attribute_all`'s result."""
    answered = [a for a in attributions if a.response_s is not None]
    clean = [a.response_s for a in answered if a.stalled_s == 0]
    s = Summary(
        percentiles_ms([a.response_s for a in answered]),  # type: ignore[misc]
        percentiles_ms(clean),  # type: ignore[arg-type]
        len(attributions),
        len(clean),
    )
    names = dict.fromkeys(k for a in answered for k in a.parts)
    s.parts_ms = {k: percentiles_ms([a.parts.get(k, 0.0) for a in answered]) for k in names}
    for a in attributions:
        if a.cause is not None:
            s.over_limit[a.cause] = s.over_limit.get(a.cause, 0) + 1
        if a.cause == "gateway_busy":
            s.busy_with[a.busy_with] = s.busy_with.get(a.busy_with, 0) + 1
        if a.cause == "frame_ahead":
            s.behind[a.behind] = s.behind.get(a.behind, 0) + 1
        if a.miss_cause is not None:
            s.misses[a.miss_cause] = s.misses.get(a.miss_cause, 0) + 1
    return s
