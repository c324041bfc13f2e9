"""``valter report RUN.mcap [--out DIR] [--json]``: summary and plots of a gateway recording.

Reads the MCAP with :mod:`valter.recording` only (a recording cut short by a crash reads
up to its last complete chunk). The summary: cycles; misses as the controller counted them
(the gateway's ``/gateway/summary`` in the file, ``summary_recorded``; None in a recording
cut short, which has none) and, as a diagnostic beside them, the cycles the gateway's own
deadline judged late, by class; the gateway's reply latency (request read to reply
written) p50/p99/p99.9/max (ms); correction statistics (per axis, mm and degrees, in the
ALTER frame); standoff error RMS/max (mm, all cycles and after the first second of ALTER);
per sensor key, the accepted samples recorded and the ``seq`` numbers missing between them
(samples the gateway did not accept: overwritten in its Zenoh queue by a loop that far
behind, lost on the way, or rejected: ``samples_rejected`` counts those). With
``--out`` it writes ``latency_histogram.png`` and ``standoff_and_corrections.png``.

Exit codes: 0 report written, 1 the file holds no gateway cycles or is damaged (a chunk
that does not decompress, a record length beyond the file), 2 bad usage or a file that is
not MCAP.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

AXES = ("dx", "dy", "dz", "rx", "ry", "rz")
MISS_CLASSES = ("gateway", "controller", "host_stall")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report",
        help="summarise a valter-gateway MCAP recording and plot it",
        description=__doc__.split("\n\n")[0],
        epilog="Exit codes: 0 ok, 1 no gateway cycles in the file or a damaged file, 2 bad usage "
        "or not MCAP.",
    )
    p.add_argument("recording", type=Path, metavar="RUN.mcap")
    p.add_argument("--out", type=Path, metavar="DIR", help="write the PNG plots into DIR")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def _percentile(sorted_values: list[float], q: float) -> float:
    """Linear-interpolated percentile ``q`` in [0, 100] of an ascending list."""
    if len(sorted_values) == 1:
        return sorted_values[0]
    pos = (len(sorted_values) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    return sorted_values[lo] + (sorted_values[hi] - sorted_values[lo]) * (pos - lo)


def _rms(values: list[float]) -> float | None:
    return round(math.sqrt(sum(v * v for v in values) / len(values)), 4) if values else None


def _peak(values: list[float]) -> float | None:
    return round(max(abs(v) for v in values), 4) if values else None


def summarise(path: Path) -> tuple[dict[str, Any], dict[str, list]]:
    """The summary of ``path`` and the series the plots need."""
    from valter.recording import read_recording

    rec = read_recording(
        path,
        topics=[
            "/gateway/cycle",
            "/gateway/correction",
            "/alter/start",
            "/gateway/summary",
            "/sensor",
        ],
    )
    cycles = rec.topic("/gateway/cycle")
    summaries = rec.topic("/gateway/summary")
    ended = summaries[-1].data if summaries else {}  # the gateway's, at its exit
    corrections = rec.topic("/gateway/correction")
    latencies = sorted(m.data["latency_ms"] for m in cycles)
    misses = dict.fromkeys(MISS_CLASSES, 0)
    flags: dict[str, int] = {}
    for m in cycles:
        if m.data["miss"]:
            misses[m.data["miss"]] += 1
        for f in m.data["flags"]:
            flags[f] = flags.get(f, 0) + 1
    starts = rec.topic("/alter/start")
    period_s = starts[0].data["cycle_us"] / 1e6 if starts else 0.028
    first = corrections[0].data["cycle"] if corrections else 0

    def controller_time(cycle: int) -> float:
        """Controller time (s) since the first cycle: the cycle count times the period, the
        same in lockstep and wall-clock runs."""
        return ((cycle - first) & 0xFFFF) * period_s

    errors = [
        (controller_time(m.data["cycle"]), m.data["standoff_error_mm"])
        for m in corrections
        if m.data["standoff_error_mm"] is not None
    ]
    all_err = [e for _, e in errors]
    settled = [e for t, e in errors if t > 1.0]  # "after the first second"
    changes = [m.data["change"] for m in corrections if m.data["change"] is not None]
    totals = [m.data["total"] for m in cycles]
    correction_stats = {
        axis: {
            "change_rms": _rms([c[i] for c in changes]),
            "change_max": _peak([c[i] for c in changes]),
            "total_max": _peak([t[i] for t in totals]),
        }
        for i, axis in enumerate(AXES)
    }
    summary: dict[str, Any] = {
        "recording": str(path),
        "truncated": rec.truncated,
        "cycles": len(cycles),
        # the other side's view decides; the gateway's own deadline is a diagnostic
        "summary_recorded": bool(summaries),
        "misses": ended.get("misses"),
        "misses_seen_by_controller": ended.get("misses_seen_by_controller"),
        "gateway_misses": sum(misses.values()),
        "misses_by_class": misses,
        "latency_p50_ms": round(_percentile(latencies, 50), 4) if latencies else None,
        "latency_p99_ms": round(_percentile(latencies, 99), 4) if latencies else None,
        "latency_p999_ms": round(_percentile(latencies, 99.9), 4) if latencies else None,
        "latency_max_ms": round(latencies[-1], 4) if latencies else None,
        "flags": flags,
        "corrections": correction_stats,
        "standoff_rms_mm": _rms(all_err),
        "standoff_max_mm": _peak(all_err),
        "standoff_rms_mm_settled": _rms(settled),
        "standoff_max_mm_settled": _peak(settled),
        "samples": sample_gaps(m.data for m in rec.topic("/sensor")),
    }
    series = {
        "latency_ms": latencies,
        "error_t_s": [t for t, _ in errors],
        "error_mm": all_err,
        "change_t_s": [controller_time(m.data["cycle"]) for m in cycles],
        "total": totals,
    }
    return summary, series


def sample_gaps(records) -> dict[str, dict[str, int]]:
    """Per sensor key of the accepted samples recorded (``/sensor`` records: key, verdict,
    payload; a refused sample, a forged one included, may name any ``seq``), how many
    distinct ``seq`` numbers there are and how many are missing between the lowest and the
    highest (a probe restarted from a lower ``seq`` overlaps: its gaps and samples are
    undercounted)."""
    seqs: dict[str, set[int]] = {}
    for record in records:
        if record.get("verdict") != "accepted":  # a forged or refused one names any seq
            continue
        payload = record.get("payload")
        seq = payload.get("seq") if isinstance(payload, dict) else None
        if isinstance(seq, int) and not isinstance(seq, bool):
            seqs.setdefault(record.get("key", "?"), set()).add(seq)
    out = {}
    for key, found in sorted(seqs.items()):
        missing = max(found) - min(found) + 1 - len(found)
        out[key] = {"recorded": len(found), "missing": missing}
    return out


def plot(series: dict[str, list], out: Path) -> list[Path]:
    """Write the latency histogram and the standoff/correction plot into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.hist(series["latency_ms"], bins=60, color="tab:blue")
    ax.set_xlabel("reply latency, request's last byte to reply written (ms)")
    ax.set_ylabel("cycles")
    ax.set_yscale("log")
    ax.set_title("valter-gateway reply latency")
    fig.tight_layout()
    path = out / "latency_histogram.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.plot(series["error_t_s"], series["error_mm"], lw=0.8)
    a1.set_ylabel("standoff error (mm)")
    a1.axhline(0.0, color="k", lw=0.5)
    a1.set_title("standoff error and ALTER offset over time")
    for i, axis in enumerate(AXES[:3]):
        a2.plot(series["change_t_s"], [t[i] for t in series["total"]], lw=0.8, label=axis)
    a2.set_ylabel("total offset (mm)")
    a2.set_xlabel("controller time since the first cycle (s, cycles x period)")
    a2.legend(loc="upper right")
    fig.tight_layout()
    path = out / "standoff_and_corrections.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written


def _damage() -> tuple[type[BaseException], ...]:
    """What reading a damaged MCAP raises beyond what the reader reports as truncation: a
    chunk that does not decompress, a flipped length asking for more memory than there is."""
    import struct

    import zstandard
    from mcap.exceptions import McapError

    return (zstandard.ZstdError, McapError, MemoryError, struct.error, EOFError)


def run(args: argparse.Namespace) -> int:
    if args.recording.is_dir():
        print(f"valter report: {args.recording} is a directory; give an MCAP file", file=sys.stderr)
        return 2
    try:
        summary, series = summarise(args.recording)
    except (OSError, ValueError) as exc:
        print(f"valter report: {args.recording}: {exc}", file=sys.stderr)
        return 2
    except _damage() as exc:
        reason = str(exc) or type(exc).__name__
        print(f"valter report: {args.recording} is damaged ({reason})", file=sys.stderr)
        return 1
    if summary["cycles"] == 0:
        print(f"valter report: {args.recording}: no /gateway/cycle messages", file=sys.stderr)
        return 1
    if args.out is not None:
        summary["plots"] = [str(p) for p in plot(series, args.out)]
    if args.json:
        print(json.dumps(summary))
        return 0
    s = summary
    print(f"recording      {s['recording']}{' (truncated)' if s['truncated'] else ''}")
    print(f"cycles         {s['cycles']}")
    counted = s["misses"]
    if counted is None:
        why = "summary has no count" if s["summary_recorded"] else "recording has no summary"
        counted = f"not known: the {why}"
    print(f"misses         {counted} (as the controller counted them)")
    print(
        f"gateway late   {s['gateway_misses']} by its own deadline (a diagnostic): "
        + ", ".join(f"{k} {v}" for k, v in s["misses_by_class"].items())
    )
    print(
        f"latency (ms)   gateway's read to write: p50 {s['latency_p50_ms']}  "
        f"p99 {s['latency_p99_ms']}  p99.9 {s['latency_p999_ms']}  max {s['latency_max_ms']}"
    )
    print(
        f"standoff (mm)  RMS {s['standoff_rms_mm']}  max {s['standoff_max_mm']}  "
        f"after 1 s: RMS {s['standoff_rms_mm_settled']}  max {s['standoff_max_mm_settled']}"
    )
    print("corrections    axis  change RMS  change max  total max  (mm / deg, ALTER frame)")
    for axis, c in s["corrections"].items():
        print(
            f"               {axis:4}  {c['change_rms']!s:>10}  {c['change_max']!s:>10}  "
            f"{c['total_max']!s:>9}"
        )
    for key, n in s["samples"].items():
        print(f"samples        {key}: {n['recorded']} recorded, {n['missing']} missing (seq gaps)")
    for p in s.get("plots", []):
        print(f"wrote          {p}")
    return 0
