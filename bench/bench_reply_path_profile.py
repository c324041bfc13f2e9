"""Where the gateway's reply path spends its time, phase by phase.

The in-process harness of :mod:`bench.bench_reply_path` (PUMA 560 correction with the
null-space roll and the cylinder estimator, WORLD cumulative mode, wall-clock sample
choice) with ``time.perf_counter_ns`` around each phase of one request's answer, nested as
they run: the link and session decode (``HostSession.feed`` up to the request event), the
sample choice (``SampleIntake.latest_valid``: its freshness only), ``ReplyPath.on_request``
and inside it ``Corrector.step`` (which sends the reply computed ahead), and the reply's
encoding and queueing (``HostSession.reply``). "Other" is the whole ``_on_data`` less the
phases (the dispatch, the write, the record, the timer). Before the request, at the quiet
window's cut-off, ``Corrector.propose`` computes the reply ahead with its clamp
(``clamp_to_caps``), as the loop does. The after-reply work
(``ReplyPath.prepare_step``, in two halves: the redundancy term, then the estimator's
update, the prediction table and the linearisation) is timed too: it is what the slack
does so that the reply does not.

``python -m bench.bench_reply_path_profile --cprofile`` prints cProfile's view of
``_on_data`` instead (per function, slower by the profiler's own cost). ``--clock cpu``
times each phase in the thread's CPU time (``time.thread_time_ns``) instead of the wall
clock: on a loaded machine the time the thread was not running is left out, so two
versions compare (the cache misses of a shared core stay in; each timer costs more).
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import pstats
import time
from collections.abc import Callable

import numpy as np

from bench.bench_reply_path import _harness

TITLE = "Gateway reply path, phase by phase (in-process)"

#: (label, owner path from the gateway, attribute), outermost first
PHASES = (
    ("link + session decode", "session", "feed"),
    ("sample choice", "intake", "latest_valid"),
    ("ReplyPath.on_request", "path", "on_request"),
    ("  Corrector.step", "path.corrector", "step"),
    ("reply encode + queue", "session", "reply"),
    ("before the request, at the cut-off: Corrector.propose", "path.corrector", "propose"),
    ("  clamp_to_caps (in propose; in step if nothing was proposed)",
     "module:gateway.correction", "clamp_to_caps"),
    ("after the reply: prepare_step (each half)", "path", "prepare_step"),
)  # fmt: skip


def _owner(gw, path: str):
    if path.startswith("module:"):
        import importlib

        return importlib.import_module(path.removeprefix("module:"))
    obj = gw
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _timed(
    fn: Callable,
    into: list[int],
    busy: Callable[[], bool] | None = None,
    clock: Callable[[], int] = time.perf_counter_ns,
) -> Callable:
    """``fn`` timed into ``into`` (ns of ``clock``), only the calls when ``busy()`` is true
    (if given)."""

    def wrapper(*args, **kwargs):
        if busy is not None and not busy():
            return fn(*args, **kwargs)
        t0 = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            into.append(clock() - t0)

    return wrapper


def _instrument(gw, clock: Callable[[], int]) -> tuple[dict[str, list[int]], Callable[[], None]]:
    """Wrap each phase (on the instance, or the module's function the step calls), timed
    by ``clock``; the durations per phase and what undoes the module's wrapping."""
    times: dict[str, list[int]] = {"whole _on_data": []}
    undo = []
    for label, path, attr in PHASES:
        owner = _owner(gw, path)
        if path.startswith("module:"):
            undo.append((owner, attr, getattr(owner, attr)))
        times[label] = []
        # prepare_step is also called, with nothing to do, at the start of on_request
        busy = (lambda: bool(gw.path._unprepared)) if attr == "prepare_step" else None
        setattr(owner, attr, _timed(getattr(owner, attr), times[label], busy, clock))
    gw._on_data = _timed(gw._on_data, times["whole _on_data"], clock=clock)

    def restore() -> None:
        for owner, attr, original in undo:
            setattr(owner, attr, original)

    return times, restore


CLOCKS = {"wall": time.perf_counter_ns, "cpu": time.thread_time_ns}


def measure(gap_s: float, n: int, clock: str = "wall") -> dict[str, np.ndarray]:
    """Per phase, its durations (us of ``clock``, a key of :data:`CLOCKS`) over ``n``
    requests, sleeping ``gap_s`` before each."""
    gw, one, _after = _harness(28_000)
    for c in range(1, 200):
        one(c)
    times, restore = _instrument(gw, CLOCKS[clock])
    try:
        for c in range(200, 200 + n):
            one(c, gap_s)
    finally:
        restore()
    out = {k: np.array(v[-n:], dtype=float) / 1e3 for k, v in times.items()}
    phases = ("link + session decode", "sample choice", "ReplyPath.on_request")
    out["other"] = out["whole _on_data"] - sum(out[k] for k in phases) - out["reply encode + queue"]
    return out


def run(quick: bool, n: int | None = None, clock: str = "wall") -> str:
    n = n or (100 if quick else 600)
    gc_was = gc.isenabled()
    gc.disable()  # as the daemon runs
    try:
        warm, cold = measure(0.0, n, clock), measure(0.028, n, clock)
    finally:
        if gc_was:
            gc.enable()
    lines = [
        "| phase | back to back p50 us | p99 us | after sleeping 28 ms p50 us | p99 us |",
        "|---|---:|---:|---:|---:|",
    ]
    for label in ("whole _on_data", *(p[0] for p in PHASES), "other"):
        w, c = warm[label], cold[label]
        name = label.replace("  ", "&nbsp;&nbsp;")
        lines.append(
            f"| {name} | {np.percentile(w, 50):.1f} | {np.percentile(w, 99):.1f} | "
            f"{np.percentile(c, 50):.1f} | {np.percentile(c, 99):.1f} |"
        )
    return "\n".join(lines) + (
        f"\n\n{n} requests each way, {clock} clock, three samples checked before each sleep. "
        "Nested phases are part of the one above them; the timers themselves add about "
        "0.2 us each (wall) or 1 us (cpu). "
        "prepare_step runs after the reply is written (the slack, two items), not in the "
        "reply path."
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_reply_path_profile")
    parser.add_argument("--cprofile", action="store_true", help="cProfile of _on_data")
    parser.add_argument("-n", type=int, default=600, help="requests (default 600)")
    parser.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="wall",
        help="time the phases by the wall clock (default) or the thread's CPU time",
    )
    args = parser.parse_args(argv)
    if not args.cprofile:
        print(run(quick=False, n=args.n, clock=args.clock))
        return 0
    gw, one, _after = _harness(28_000)
    for c in range(1, 200):
        one(c)
    profile, on_data = cProfile.Profile(), gw._on_data

    def profiled(data: bytes, read_ns: int) -> None:
        profile.enable()
        try:
            on_data(data, read_ns)
        finally:
            profile.disable()

    gw._on_data = profiled
    gc.disable()
    for c in range(200, 200 + args.n):
        one(c)
    pstats.Stats(profile).sort_stats("cumulative").print_stats(30)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
