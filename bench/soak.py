"""The soak (``make soak``, not in CI): the full loop in wall-clock mode for an hour.

The emulator runs a two-ring scan in a ``FOR`` loop (one ALTER session per pass; the rings
alternate, so joint 6 is back where it started after each pass: one ring repeated would
wind it 340 degrees further every pass, into its limit) on its
real-time clock, the ultrasound plugin samples at 1 kHz, the gateway records. Every minute
the soak reads each process's resident memory (VmRSS, /proc) and the recording's size;
at the end it reads the recording and the controller's events and reports, per ten
minutes, the misses by class as the controller counted them (each explained by the
gateway's classification: host stall, controller, gateway) and the gateway's reply-latency
percentiles, and the RSS growth of each process in MB per hour (aim: under 5).

Where SCHED_FIFO is allowed (root, or an RLIMIT_RTPRIO), the emulator's controller loop runs
at priority 60 and the gateway's loop at 50, as they would next to an arm; the machine's
1-minute load average is sampled with the memory and reported per window, so a soak run
beside other work says so.

``VALTER_SOAK_SECONDS`` sets the length (default 3600). Writes the tables to stdout and,
with ``--doc FILE``, into FILE's soak section. Exit codes: 0 ran, 1 a process failed,
2 bad usage.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.faults import write_doc
from bench.gateway_rig import RT_PRIORITY, realtime_flags
from bench.loop_harness import Loop
from bench.loop_run import LoopSpec

WINDOW_S = 600.0
SAMPLE_EVERY_S = 60.0
SCAN_S = 20.4  # one pass of the two-ring scan (about 730 cycles of 28 ms)


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


#: the second growth fit starts here (s): the allocator's pools, the libraries' pages and
#: the stall monitor's ring (4096 gaps) are still filling in the first minutes
SETTLED_S = 600.0


def growth_mb_per_h(
    times_s: list[float], values: list[float], after_s: float | None = None
) -> float | None:
    """Least-squares slope (MB/h) of RSS over time after the first sample (start-up
    excluded) or, with ``after_s``, of the samples from ``after_s`` on; None with fewer
    than three samples."""
    keep = [i for i, t in enumerate(times_s) if (i > 0 if after_s is None else t >= after_s)]
    if len(keep) < 3:
        return None
    t = np.asarray([times_s[i] for i in keep]) / 3600.0
    return float(np.polyfit(t, np.asarray([values[i] for i in keep]), 1)[0])


def _cycles(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= 255:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: an integer in 0..255")
    return n


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--doc", type=Path, help="replace the soak section of FILE (a .md)")
    p.add_argument(
        "--timeout-cycles", type=_cycles, metavar="N",
        help="the emulator's --timeout-cycles (consecutive misses before REPLY_TIMEOUT, "
        "0-255; default the emulator's): 255 keeps one ALTER session per pass on a loaded "
        "machine, to compare long sessions with many short ones",
    )  # fmt: skip
    args = p.parse_args(argv)
    try:
        seconds = float(os.environ.get("VALTER_SOAK_SECONDS", "3600"))
    except ValueError:
        p.error("VALTER_SOAK_SECONDS must be a number of seconds")
    if not 60 <= seconds <= 86400:
        p.error(f"VALTER_SOAK_SECONDS = {seconds:g}; allowed 60..86400")
    # SIGTERM stops the processes as Ctrl-C does (the Loop's exit), not orphaning them
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    passes = max(1, int(seconds / SCAN_S) + 1)
    rt = realtime_flags()
    emulator_rt = ("--realtime-priority", str(RT_PRIORITY + 10)) if rt else ()
    if args.timeout_cycles is not None:
        emulator_rt += ("--timeout-cycles", str(args.timeout_cycles))
    spec = LoopSpec(
        clock="wall", relay=False, rings=2, repeat=passes, timeout_s=seconds + 120,
        sensor_args=("--trigger", "rate", "--rate", "1000"),
        gateway_args=("--duration-s", f"{seconds:g}", *rt), emulator_args=emulator_rt,
    )  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="valter-soak-") as tmp:
        with Loop(spec, Path(tmp), name="soak") as loop:
            t0 = time.monotonic()
            samples = Samples(list(loop.procs))
            restarts: list[tuple[float, str]] = []
            every = min(SAMPLE_EVERY_S, seconds / 10)
            next_sample = 0.0
            while (now := time.monotonic() - t0) < seconds:
                if loop.procs["gateway"].poll() is not None:
                    break
                if loop.procs["emulator"].poll() is not None:
                    # the controller stopped its program (an error ends it, as on a real
                    # one): the operator restarts it; the gateway reopens the same link
                    restarts.append((now, last_error(loop.events)))
                    print(f"{now:7.0f} s  emulator stopped ({restarts[-1][1]}); restarting",
                          file=sys.stderr, flush=True)  # fmt: skip
                    loop.restart_emulator()
                if now >= next_sample:
                    samples.take(now, loop)
                    next_sample += every
                time.sleep(min(1.0, max(0.05, seconds - now)))
            loop.procs["emulator"].terminate()
            run = loop.finish()
        text = report(run, samples, restarts, seconds, bool(rt))
    print(text)
    if args.doc:
        write_doc(args.doc, text, begin=SOAK_BEGIN, end=SOAK_END)
    return 0 if run.summary is not None else 1


SOAK_BEGIN = "<!-- soak: begin (python -m bench.soak --doc) -->"
SOAK_END = "<!-- soak: end -->"


class Samples:
    """Every sample's time (s from the start), each process's RSS (MB) and pid, the
    recording's size (bytes) and the 1-minute load average."""

    def __init__(self, names: list[str]) -> None:
        self.times: list[float] = []
        self.rss: dict[str, list[float]] = {name: [] for name in names}
        self.pids: dict[str, list[int]] = {name: [] for name in names}
        self.sizes: list[int] = []
        self.load: list[float] = []

    def take(self, now: float, loop: Loop) -> None:
        self.times.append(now)
        for name, proc in loop.procs.items():
            self.rss[name].append(rss_mb(proc.pid) or float("nan"))
            self.pids[name].append(proc.pid)
        self.sizes.append(loop.recording.stat().st_size if loop.recording.exists() else 0)
        self.load.append(os.getloadavg()[0])
        mem = "  ".join(f"{n} {v[-1]:.1f} MB" for n, v in self.rss.items())
        print(f"{now:7.0f} s  {mem}  recording {self.sizes[-1] / 1e6:.1f} MB  "
              f"load {self.load[-1]:.2f}", file=sys.stderr, flush=True)  # fmt: skip

    def longest_run(self, name: str) -> tuple[list[float], list[float]]:
        """Times and RSS of the process instance of ``name`` sampled most often (a
        restarted emulator is a new process: its memory is fitted on its own)."""
        pids = self.pids[name]
        best = max(set(pids), key=pids.count) if pids else None
        keep = [i for i, p in enumerate(pids) if p == best]
        return [self.times[i] for i in keep], [self.rss[name][i] for i in keep]


def last_error(events: list[dict]) -> str:
    """Why the controller's program last stopped: its error's name, else how it ended."""
    ended = "exited"
    for event in reversed(events):
        kind = event.get("event")
        if kind == "error":
            return str(event.get("name"))
        if kind == "program_end" and ended == "exited":
            ended = f"program end: {event.get('reason')}"
        if kind == "program_start":
            break
    return ended


def run_start(run) -> float:
    """The monotonic time (s) of the run's first emulator event."""
    return min((e["seen_s"] for e in run.events), default=0.0)


def report(run, samples: Samples, restarts, seconds, realtime: bool) -> str:
    from valter.recording import read_recording

    times, sizes, load = samples.times, samples.sizes, samples.load

    rec = read_recording(run.recording, topics=["/gateway/cycle"])
    cycles = [m for m in rec.messages]
    t_first = cycles[0].log_time_ns if cycles else 0
    lines = [
        f"Soak: {seconds / 60:.0f} min wall clock, probe 1 kHz, recording on; "
        f"{len(cycles)} cycles recorded, recording {sizes[-1] / 1e6 if sizes else 0:.1f} MB; "
        + (
            "emulator and gateway under SCHED_FIFO (60, 50)."
            if realtime
            else "normal scheduling (SCHED_FIFO not allowed here)."
        ),
        "",
        f"Controller program stops (each restarted at once): {len(restarts)}"
        + (": " + ", ".join(f"{t / 60:.1f} min {why}" for t, why in restarts) if restarts else "")
        + ".",
        "",
        "| window | cycles | controller misses | by class (gateway / controller / host stall) "
        "| latency p50 | p99 | p99.9 | max | load (1 min avg, max) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    # when the soak's reader saw each miss (cycle numbers restart with the emulator)
    missed_at_s = [e["seen_s"] - run_start(run) for e in run.events
                   if e.get("event") == "reply_missed"]  # fmt: skip
    n_windows = max(1, int(np.ceil(seconds / WINDOW_S)))
    for w in range(n_windows):
        lo, hi = w * WINDOW_S * 1e9, (w + 1) * WINDOW_S * 1e9
        win = [m for m in cycles if lo <= m.log_time_ns - t_first < hi]
        if not win:
            continue
        lat = np.array([m.data["latency_ms"] for m in win])
        classes = {"gateway": 0, "controller": 0, "host_stall": 0}
        for m in win:
            if m.data.get("miss") in classes:
                classes[m.data["miss"]] += 1
        c_miss = sum(1 for t in missed_at_s if lo <= t * 1e9 < hi)
        in_window = [v for t, v in zip(times, load, strict=True) if lo <= t * 1e9 < hi]
        lines.append(
            f"| {w * 10}-{(w + 1) * 10} min | {len(win)} | {c_miss} | "
            f"{classes['gateway']} / {classes['controller']} / {classes['host_stall']} | "
            + " | ".join(f"{np.percentile(lat, q):.3f} ms" for q in (50, 99, 99.9))
            + f" | {lat.max():.2f} ms | {max(in_window, default=float('nan')):.2f} |"
        )
    lines += ["", "| process | RSS at 1 min | RSS at end | growth (MB/h, fit after 1 min) "
              f"| growth (MB/h, fit after {SETTLED_S / 60:.0f} min) |",
              "|---|---|---|---|---|"]  # fmt: skip
    for name, values in samples.rss.items():
        run_times, run_values = samples.longest_run(name)
        g = growth_mb_per_h(run_times, run_values)
        settled = growth_mb_per_h(run_times, run_values, SETTLED_S)
        first = values[1] if len(values) > 1 else values[0] if values else float("nan")
        lines.append(
            f"| {name} | {first:.1f} MB | {values[-1] if values else float('nan'):.1f} MB | "
            f"{'-' if g is None else f'{g:+.2f}'} | "
            f"{'-' if settled is None else f'{settled:+.2f}'} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
