"""valter-gateway's response time as the controller sees it (issue 9, item 5).

The controller is the conformance suite's (``valter.conformance.as_controller``): its own
DDCMP station on a pty it creates, requests on the cycle grid, every byte of both
directions held to the wire time of the rate and stamped by the line model
(protocols/val2-alter.md TIM-1, TIM-10). For every cycle it measures the time from the
request's last byte to the reply's first byte and to its last byte, and counts each miss
(reply's last byte after the boundary it is applied at, less the 1 ms guard) by cause:
``host stall`` (this machine paused: the stall monitors, one pinned to each CPU
(valter.stall.CpuStallMonitors), saw gaps of 1.5 ms or more lasting at least the
lateness, counting from the first request of a run of late requests: the controller's
own stalls and the backlog they leave on its paced line), ``controller late`` (the
suite's own request went out late by more than those stalls explain), ``gateway`` (none
of those). The gateway's own figures (request read to reply written, its misses by class)
stand beside them as a diagnostic.

A second table attributes the time (valter.response_attribution): every cycle's window
[request's last byte, reply's first byte] is split with the gateway's own times of the
cycle (``--timing-log``: its loop busy when the byte came, its wake-up, its reply path)
and the line's (a frame queued ahead of the reply), and each response over 1 ms and each
miss gets one cause; percentiles are given over all cycles and over the cycles no stall
overlapped, with what the gateway's loop was busy with and which frame a reply waited
behind. A third table gives each part's p50 and p99.

With SCHED_FIFO allowed, the gateway runs at priority 50, the suite's controller one above
it and the stall monitors one above that (as in bench_gateway). The gateway corrects
(the default) on ultrasound samples published at 1 kHz by a separate process, and records
to MCAP.

Runs: 28 ms cycles at 19200 and at 9600 baud (paced), and 4 ms cycles unpaced (the rate
of KUKA RSI and ABB EGM; reply lead from the spec's rule, L = 2). Each 60 s by default
(``--quick``: 10 s); ``BENCH_GATEWAY_SECONDS=600`` gives the issue's 10-minute soak;
``BENCH_CONTROLLER_VIEW_RUNS=19200`` (or ``9600``, ``4ms``, comma-separated) runs only those.
``BENCH_GATEWAY_CPUS=1`` gives the gateway those CPUs (its ``--cpus``) and keeps the
suite's controller and the sample publisher off them (a CPU of the gateway's own, as next
to an arm); the stall monitors stay one per CPU.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

from bench.gateway_rig import (
    PUBLISHER,
    RT_PRIORITY,
    controller_priority,
    cpu_split,
    realtime_flags,
    stop,
    wait_listening,
    with_repo_on_path,
)
from bench.pty_floor import round_trips
from valter.protocol import Cycles
from valter.response_attribution import (
    HOST_PARTS,
    HostTimes,
    Summary,
    Window,
    attribute_all,
    summarize,
)

TITLE = "Controller-observed response time of valter-gateway (28 ms paced, 4 ms unpaced)"
RUNS = {
    "19200": ("28 ms, 19200 baud, paced", 19200, 0.028, True),
    "9600": ("28 ms, 9600 baud, paced", 9600, 0.028, True),
    "4ms": ("4 ms, unpaced pty", 4_000_000, 0.004, False),
}


def selected_runs() -> list[tuple[str, int, float, bool]]:
    """The runs named in ``BENCH_CONTROLLER_VIEW_RUNS`` (comma-separated keys of
    :data:`RUNS`, e.g. ``19200`` for a 10-minute run of that one; unset: all)."""
    names = os.environ.get("BENCH_CONTROLLER_VIEW_RUNS", "")
    keys = [k.strip() for k in names.split(",") if k.strip()] or list(RUNS)
    unknown = [k for k in keys if k not in RUNS]
    if unknown:
        raise SystemExit(
            f"BENCH_CONTROLLER_VIEW_RUNS: unknown run {', '.join(unknown)}; "
            f"allowed: {', '.join(RUNS)}"
        )
    return [RUNS[k] for k in keys]


#: the stall monitors' SCHED_FIFO priority: above the controller (RT_PRIORITY + 1)
MONITOR_PRIORITY = RT_PRIORITY + 2
STALL_THRESHOLD_S = 0.0015
#: the gateway's recorded events that say why it ended ALTER itself
ENDING = ("data_loss", "stop")


def _kind(item) -> str:
    """ACK, NAK, REP, ... for a control frame; the message's class for a message."""
    kind = getattr(item, "type", None)
    return getattr(kind, "name", None) or type(item).__name__


def unwrapped(cycles: Iterable[int]) -> Iterator[int]:
    """16-bit wire cycle numbers, in order, as a count that does not wrap (a step back of
    more than half the range is a wrap): a ten-minute run at 4 ms has 150,000 cycles, and
    pairing the timing log with the controller's cycles by the wire number matched cycles
    65,536 apart."""
    count = None
    for cycle in cycles:
        count = cycle if count is None else Cycles.unwrap(cycle, count)
        yield count


def attribution(
    role, timing_log: Path, gateway_cpus: set[int] | None = None
) -> tuple[Summary, str]:
    """The attribution of every cycle of ``role``'s session (valter.response_attribution)
    with the gateway's timing log (``gateway_cpus``: the CPUs it is pinned to, whose
    monitors' stalls excuse it while it ran); returns the summary and the stall monitors'
    scheduling."""
    from gateway.timing_log import read_timing_log
    from valter.protocol.timing import CONTROLLER_GUARD_S

    b, t = role.budget, role.cycle_s
    log = read_timing_log(timing_log) if timing_log.exists() else []
    by_cycle = {
        n: HostTimes(e["idle_ns"] / 1e9, e["read_ns"] / 1e9, e["written_ns"] / 1e9, e["idle_after"])
        for n, e in zip(unwrapped(e["cycle"] for e in log), log, strict=True)
    }
    windows, host = [], {}
    cycles = role.sessions[0].cycles
    for n, c in zip(unwrapped(c.cycle for c in cycles), cycles, strict=True):
        first = c.replies[0] if c.replies else None
        due = c.boundary + b.reply_lead * t - CONTROLLER_GUARD_S
        reply = (first[1], first[2]) if first else (None, None)
        late = c.request_late_s(b.request_wire_s)
        windows.append(Window(c.cycle, c.boundary, c.req_last, *reply, due, late))
        if n in by_cycle:
            host[len(windows) - 1] = by_cycle[n]
    all_stalls = [(s.start_ns / 1e9, s.end_ns / 1e9, s.cpu) for s in role.stalls.stalls()]
    stalls = [(a, b) for a, b, _ in all_stalls]
    own = None
    if gateway_cpus is not None:
        own = [(a, b) for a, b, cpu in all_stalls if cpu in gateway_cpus]
    frames = [(r.first, r.last, _kind(r.message)) for r in role.inbox]
    frames += [(r.first, r.last, _kind(r.item)) for r in role.controls]
    found = attribute_all(windows, stalls, frames, role.line.byte_s, host, own_cpu_stalls=own)
    return summarize(found), role.stalls.scheduling


def run_one(tmp: Path, baud: int, cycle_s: float, paced: bool, seconds: float, rt: list[str]):
    """One run: the suite's controller against valter-gateway; returns (controller view,
    gateway summary, attribution summary)."""
    from valter.bus import free_port
    from valter.conformance.as_controller import ControllerRole
    from valter.conformance.line import Line
    from valter.conformance.report import Report
    from valter.stall import CpuStallMonitors

    link = tmp / f"serial{baud}"
    zport = free_port()
    line = Line(baud, pty_link=link, paced=paced)
    procs: list[subprocess.Popen] = []
    cpus, rest = cpu_split()
    elsewhere = None if rest is None else (lambda: os.sched_setaffinity(0, rest))
    before = os.sched_getaffinity(0)
    try:
        gw = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "gateway.cli",
                "--port",
                str(link),
                "--baud",
                str(baud),
                "--listen",
                f"tcp/127.0.0.1:{zport}",
                "--record",
                str(tmp / f"run{baud}.mcap"),
                "--timing-log",
                str(tmp / f"timing{baud}.jsonl"),
                "--json-summary",
                "--sessions",
                "1",
                *rt,
                *cpus,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        procs.append(gw)
        wait_listening(zport, gw)  # a publisher started before the listener may never link
        procs.append(
            subprocess.Popen(
                [*PUBLISHER, str(zport)], env=with_repo_on_path(), preexec_fn=elsewhere
            )
        )
        if rest is not None:
            os.sched_setaffinity(0, rest)  # the suite's controller (this thread)
        time.sleep(1.0)
        role = ControllerRole(line, Report("host", str(link), baud), cycle_s=cycle_s)
        # one monitor per CPU, above the controller: a steal of either vCPU is seen
        role.stalls = CpuStallMonitors(
            STALL_THRESHOLD_S, 0.0005, cpus=before, priority=MONITOR_PRIORITY if rt else 0
        )
        restore = controller_priority(rt)  # the reference clock: one above the gateway
        try:
            view = role.measure(round(seconds / cycle_s))
        finally:
            if restore is not None:
                os.sched_setscheduler(0, *restore)
        out, _ = gw.communicate(timeout=30)
        lines = [x for x in out.splitlines() if x.startswith("{")]
        summary = json.loads(lines[-1]) if lines else {}
        if not summary.get("samples_accepted"):
            raise RuntimeError(
                f"{baud} baud run invalid: the gateway accepted no samples ({view['cycles']} "
                "cycles before it ended ALTER for want of data); the publisher did not reach it"
            )
        gateway_cpus = None if rest is None else before - rest
        found, scheduling = attribution(role, tmp / f"timing{baud}.jsonl", gateway_cpus)
        view["monitors"] = scheduling
        view["stalls_by_cpu"] = {cpu: s.count for cpu, s in role.stalls.summary_by_cpu().items()}
        if view["host_ended_at"] is not None:
            view["host_end_why"] = ending_events(tmp / f"run{baud}.mcap")
        return view, summary, found
    finally:
        os.sched_setaffinity(0, before)
        stop(procs)
        line.close()


def ending_events(recording: Path) -> list[str]:
    """What the gateway's recording says of why it ended ALTER before the controller did:
    the texts of its ``data_loss`` and ``stop`` events (gateway.dispatch, gateway.loop)."""
    from valter.recording.reader import read_recording

    events = read_recording(recording, ["/gateway/event"]).messages
    return [f"{m.data['kind']}: {m.data['text']}" for m in events if m.data["kind"] in ENDING]


def _ms(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def _row(label: str, view: dict, gw: dict) -> str:
    first, last, miss = view["reply_first_ms"], view["reply_last_ms"], view["misses"]
    own = (
        f"{_ms(gw.get('latency_p50_ms'))} / {_ms(gw.get('latency_p99_ms'))} / "
        f"{_ms(gw.get('latency_p999_ms'))}"
        if gw
        else "no summary"
    )
    classes = gw.get("misses_by_class", {})
    return (
        f"| {label} | {view['cycles']} | {view['reply_lead']} | {view['host_deadline_ms']:.2f} | "
        f"{_ms(first['p50'])} | {_ms(first['p99'])} | {_ms(first['p999'])} | "
        f"{_ms(last['p50'])} | {_ms(last['p99'])} | {_ms(last['p999'])} | "
        f"{miss['host_stall']} | {miss['controller_late']} | {miss['host']} | "
        f"{view['host_stalls']} | {own} | {classes or '-'} |"
    )


def _causes(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1])) or "-"


def _attribution_row(label: str, view: dict, a: Summary) -> str:
    p, q = a.all_ms, a.unstalled_ms
    over = _causes(a.over_limit)
    if a.busy_with:
        over += f" (gateway busy after: {_causes(a.busy_with)})"
    if a.behind:
        over += f" (frame ahead: {_causes(a.behind)})"
    stalls = ", ".join(f"CPU {c}: {n}" for c, n in view["stalls_by_cpu"].items())
    return (
        f"| {label} | {a.cycles} | {a.unstalled} | {_ms(p['p50'])} | {_ms(p['p99'])} | "
        f"{_ms(p['p999'])} | {_ms(q['p50'])} | {_ms(q['p99'])} | {_ms(q['p999'])} | "
        f"{over} | {_causes(a.misses)} | {stalls} |"
    )


def _parts_row(label: str, a: Summary) -> str:
    cells = " | ".join(
        f"{_ms(a.parts_ms[k]['p50'])} / {_ms(a.parts_ms[k]['p99'])}" if k in a.parts_ms else "-"
        for k in HOST_PARTS
    )
    return f"| {label} | {cells} |"


def run(quick: bool) -> str:
    seconds = float(os.environ.get("BENCH_GATEWAY_SECONDS", "10" if quick else "60"))
    rt = realtime_flags()
    rows = [
        "| run | cycles | L | host deadline ms | to first byte p50 ms | p99 | p99.9 | "
        "to last byte p50 ms | p99 | p99.9 | miss: host stall | miss: controller late | "
        "miss: gateway | host stalls | gateway's own p50 / p99 / p99.9 ms | gateway's misses |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    table2 = [
        "",
        "",
        "Where the time goes (valter.response_attribution): responses to the first byte over "
        "all cycles and over the cycles no stall overlapped, and one cause for each response "
        "over 1 ms and for each miss.",
        "",
        "| run | cycles | no stall overlapped | all: p50 ms | p99 | p99.9 | no stall: p50 ms | "
        "p99 | p99.9 | over 1 ms, by cause | misses, by cause | stalls by CPU |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    table3 = [
        "",
        "",
        "The parts of the window, p50 / p99 ms over all cycles (each part's own percentiles: "
        "they do not add up).",
        "",
        f"| run | {' | '.join(HOST_PARTS)} |",
        f"|---|{'---|' * len(HOST_PARTS)}",
    ]
    monitors, ended = "", []
    with tempfile.TemporaryDirectory() as tmp:
        for label, baud, cycle_s, paced in selected_runs():
            print(f"   {label}, {seconds:g} s", file=sys.stderr)
            view, gw, found = run_one(Path(tmp), baud, cycle_s, paced, seconds, rt)
            rows.append(_row(label, view, gw))
            table2.append(_attribution_row(label, view, found))
            table3.append(_parts_row(label, found))
            monitors = view["monitors"]
            if view["host_ended_at"] is not None:
                why = "; ".join(view["host_end_why"]) or "no data_loss or stop event recorded"
                ended.append(f"{label}: the gateway ended ALTER at cycle {view['host_ended_at']}"
                             f" ({why}).")  # fmt: skip
    floor = [
        "",
        "",
        "The pty alone (`python -m bench.pty_floor`): a 19-byte request written, the first "
        "byte of a 21-byte reply read back, two processes at the same priorities and "
        "nothing else; time no host can see or shorten on a pty.",
        "",
        "| cycle | round trips | p50 ms | p99 | p99.9 | max |",
        "|---|---|---|---|---|---|",
    ]
    for cycle_s in (0.028, 0.004):
        f = round_trips(min(seconds, 30.0), cycle_s, RT_PRIORITY if rt else 0)
        floor.append(
            f"| {cycle_s * 1e3:g} ms | {f['count']} | {f['p50_ms']:.3f} | {f['p99_ms']:.3f} | "
            f"{f['p999_ms']:.3f} | {f['max_ms']:.3f} |"
        )
    note = (
        "\n\nTimes from the request's last byte on the line to the reply's first and last "
        "byte on the line, as the controller (the conformance suite's) sees them; both "
        "directions paced at the rate except in the 4 ms run. A miss is a reply whose last "
        "byte came after the boundary it is applied at less 1 ms. Host stalls: gaps of "
        f"{STALL_THRESHOLD_S * 1e3:g} ms or more in the stall monitors' 0.5 ms wake-ups, one "
        f"monitor pinned to each CPU ({monitors}), both CPUs counted. The gateway's own "
        "figure (request read to reply written) is a diagnostic: it cannot see a request "
        "that waits unread. "
        f"Gateway scheduling: {'SCHED_FIFO' if rt else 'normal scheduler'}. Aim: p99 to the "
        "first byte at or below 1 ms; no miss the stall monitor does not explain."
    )
    causes = (
        "\n\nCauses: host_stall (the monitors were stalled at least the excess over 1 ms, or "
        "a miss's lateness, counting the stalls that made the controller's request late, "
        "back to the first of a run of late requests, and a wait behind the previous reply "
        "when that was a stall's miss, and the gateway's time on replies a stall left with "
        "no chance (requests that came after their due time, which CYC-9 still makes it "
        "answer); with the gateway pinned, its own CPU's stalls count "
        "while it ran), controller_late (the suite's request "
        "went out over 2 ms later than those stalls explain), "
        "else the largest part of the window: gateway_busy (the request's last byte came "
        "while the gateway's loop ran a callback), gateway_wake (from then to its read: the "
        "pty's hand-over and the loop's wake-up), gateway_reply (read to reply written), "
        "frame_ahead (the reply waited on the paced line behind earlier frames), "
        "controller_read (reply written to its first byte read by the controller: the "
        "pty's hand-over and the controller's wake-up)."
    )
    if ended:
        note += "\n\n" + " ".join(ended)
    tables = "\n".join(table2) + causes + "\n".join(table3)
    return "\n".join(rows) + note + tables + "\n".join(floor)
