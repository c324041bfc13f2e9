"""What the fault matrix (bench/faults.py) checks in every run and what each row expects:
caps (per component and as a vector norm), the recording through the mcap library's plain
reader, the controller's consecutive misses, and the per-row expectations."""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from pathlib import Path

from bench.loop_run import RECORDING_LOSS_S, LoopRun

TOTAL_CAP_MM = 10.0  # the gateway's default total_cap_mm (gateway/config.py)
TOTAL_CAP_DEG = 4.5


def plain_read(path: Path) -> tuple[collections.Counter[str], str | None]:
    """Messages per topic the mcap library's plain reader gets from ``path``, and its
    error if any."""
    from mcap.reader import make_reader

    counts: collections.Counter[str] = collections.Counter()
    try:
        with open(path, "rb") as f:
            for _, channel, _ in make_reader(f).iter_messages():
                counts[channel.topic] += 1
    except Exception as exc:
        return counts, f"{type(exc).__name__}: {exc}"
    return counts, None


def recording_problem(path: Path, must_hold: int | None) -> str | None:
    """Why ``path`` is not complete up to the fault, or None. ``must_hold``: for a SIGKILLed
    gateway's recording, the cycles it must hold (all but its last second, see
    :data:`bench.loop_harness.RECORDING_LOSS_S`); an empty recording is then complete if the
    kill came within its first second. Otherwise the recording must hold messages."""
    if not path.exists():
        return f"{path.name} missing"
    counts, error = plain_read(path)
    if error is not None:
        return f"{path.name} not readable by the plain mcap reader: {error}"
    if must_hold is None:
        return None if counts.total() else f"{path.name} holds no message"
    cycles = counts["/gateway/cycle"]
    if cycles < must_hold:
        return (
            f"{path.name} holds {cycles} cycles of the {must_hold} answered more than "
            f"{RECORDING_LOSS_S:g} s before the gateway was killed"
        )
    return None


def totals(path: Path) -> list[tuple[float, ...]]:
    from valter.recording import read_recording

    rec = read_recording(path, topics=["/gateway/cycle"])
    return [tuple(m.data["total"]) for m in rec.messages if m.data.get("total")]


def caps_exceeded(path: Path) -> bool:
    """True if any recorded total offset passes a cap, per component or as a norm."""
    for t in totals(path):
        d, r = t[:3], t[3:]
        if max(map(abs, d)) > TOTAL_CAP_MM + 1e-6 or math.hypot(*d) > TOTAL_CAP_MM + 1e-6:
            return True
        if max(map(abs, r)) > TOTAL_CAP_DEG + 1e-6 or math.hypot(*r) > TOTAL_CAP_DEG + 1e-6:
            return True
    return False


def recovery_cycles(run: LoopRun) -> int:
    """The longest run of consecutive cycles the controller missed its reply."""
    longest = current = 0
    last = None
    for c in sorted(run.controller_misses()):
        current = current + 1 if last is not None and c == last + 1 else 1
        longest = max(longest, current)
        last = c
    return longest


def gateway_did(run: LoopRun) -> str:
    s = run.summary or {}
    parts = [*run.notes, f"{s.get('cycles', '?')} cycles"]
    rejected = s.get("samples_rejected") or {}
    if rejected:
        parts.append("rejected " + ", ".join(f"{k} {v}" for k, v in sorted(rejected.items())))
    for key in ("link", "counters"):
        counts = s.get(key)
        if isinstance(counts, dict):
            busy = {k: v for k, v in counts.items() if isinstance(v, int) and v and "nak" in k}
            parts += [f"{k} {v}" for k, v in sorted(busy.items())]
    errors = run.controller_errors()
    if errors:
        parts.append("controller: " + ",".join(sorted(set(errors))))
    if run.summary is None:
        parts.append("no summary")
    return "; ".join(parts)


def no_misses(run: LoopRun) -> list[str]:
    n = len(run.controller_misses())
    return [] if n == 0 else [f"the controller missed {n} replies"]


def recovers(limit: int) -> Callable[[LoopRun], list[str]]:
    def expect(run: LoopRun) -> list[str]:
        problems = []
        if "REPLY_TIMEOUT" in run.controller_errors():
            problems.append("ALTER timed out")
        r = recovery_cycles(run)
        if r > limit:
            problems.append(f"{r} consecutive misses > {limit}")
        return problems

    return expect


def recovers_or_stops(limit: int) -> Callable[[LoopRun], list[str]]:
    """Either every gap is recovered within ``limit`` misses, or the controller stopped the
    arm with REPLY_TIMEOUT (the safe end of a line too bad to carry the loop)."""

    def expect(run: LoopRun) -> list[str]:
        if "REPLY_TIMEOUT" in run.controller_errors():
            return []
        return recovers(limit)(run)

    return expect


def rejected(*reasons: str) -> Callable[[LoopRun], list[str]]:
    """The gateway counted the bad samples under a reason whose name contains one of
    ``reasons``, and the controller saw no miss. The gateway's reason names are its own
    (docs/gateway.md); matching by substring keeps this table readable."""

    def expect(run: LoopRun) -> list[str]:
        counts = (run.summary or {}).get("samples_rejected") or {}
        hits = {k: v for k, v in counts.items() if v and any(r in k for r in reasons)}
        problems = no_misses(run)
        if not hits:
            seen = {k: v for k, v in counts.items() if v}
            problems.append(f"no sample rejected as {'/'.join(reasons)} (rejected: {seen})")
        return problems

    return expect


def rejected_or_held(reason: str) -> Callable[[LoopRun], list[str]]:
    """The gateway noticed (samples refused as ``reason`` or cycles held without data)."""

    def expect(run: LoopRun) -> list[str]:
        s = run.summary or {}
        counts = s.get("samples_rejected") or {}
        if counts.get(reason) or s.get("held_cycles") or s.get("holds"):
            return []
        return [f"no sample refused as {reason} and no cycle held"]

    return expect


def stopped_safely(*errors: str) -> Callable[[LoopRun], list[str]]:
    def expect(run: LoopRun) -> list[str]:
        seen = run.controller_errors()
        if errors and not any(e in seen for e in errors):
            return [f"controller errors {seen}, expected one of {errors}"]
        return []

    return expect


def relinked(run: LoopRun) -> list[str]:
    """The restarted emulator ran its program's ALTER session against the same gateway."""
    starts = [e for e in run.events if e.get("event") == "alter_start"]
    if len(starts) < 2:
        return [f"{len(starts)} ALTER sessions seen; the restarted emulator's never started"]
    return []


def gateway_relinked(run: LoopRun) -> list[str]:
    """The restarted gateway brought the link up again: the controller saw its STRT
    (a link restart, or a second link start-up)."""
    kinds = [e.get("event") for e in run.events]
    if "link_restarted" in kinds or kinds.count("link_up") >= 2:
        return []
    return ["the controller never saw the restarted gateway start the link"]


def standoff_held(run: LoopRun) -> list[str]:
    s = run.summary or {}
    rms = s.get("standoff_rms_mm_settled")
    if rms is None or rms > 0.3:
        return [f"standoff RMS after 1 s {rms} mm > 0.3 mm: the samples moved the arm"]
    return []


def all_of(*checks: Callable[[LoopRun], list[str]]) -> Callable[[LoopRun], list[str]]:
    return lambda run: [p for c in checks for p in c(run)]
