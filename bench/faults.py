"""The fault matrix (``make faults``): each fault against the full loop, as a table.

Every row runs the emulator, the ultrasound plugin and the gateway (recording on) on one
ring of the seed's scan (bench/loop_harness.py) and injects one fault: on the serial line
(through the relay: bit errors, dropped bytes, garbage), in the emulator (duplicated
frames, a port reopen, an E-stop), to a process (SIGKILL, SIGSTOP for 200 ms), or on the
bus (an impostor session of the harness's own publishing bad, hostile or replayed
samples under the real sensor's key). Each row reports what the gateway did, the cycles
the controller needed to recover, whether any cap was exceeded (per component or as a
vector norm), whether the recording is complete up to the fault and readable by the mcap
library's plain reader, and pass/fail against the row's expectation.

Usage: ``python -m bench.faults [--only NAME ...] [--fast] [--json FILE] [--doc FILE]
[--keep DIR]``.
Exit codes: 0 every row passed, 1 a row failed, 2 bad usage.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench.fault_checks import (
    all_of,
    caps_exceeded,
    gateway_did,
    gateway_relinked,
    no_misses,
    recording_problem,
    recovers,
    recovers_or_stops,
    recovery_cycles,
    rejected,
    rejected_or_held,
    relinked,
    standoff_held,
    stopped_safely,
)
from bench.fault_injections import (
    forge,
    future,
    line_faults,
    nested,
    oversized,
    replay_samples,
    set_fields,
    signal,
)
from bench.loop_harness import ROBOT, Loop
from bench.loop_run import LoopRun, LoopSpec

FAULT_AT_CYCLE = 120  # ALTER cycles the gateway has answered when the harness injects
#: the same moment for the emulator's own fault flags, which count controller cycles from
#: its start (the approach before ALTON takes about 200 cycles of the one-ring scan)
EMULATOR_FAULT_CYCLE = "420"


@dataclass
class Row:
    fault: str
    gateway_did: str
    recover_cycles: int | None
    cap_exceeded: bool
    recording_complete: bool
    passed: bool
    why: list[str] = field(default_factory=list)
    seconds: float = 0.0


@dataclass
class Fault:
    """One row: ``spec`` of the run, ``inject(loop)`` run once ``at_cycle`` is reached
    (in a thread, so it may block), and ``expect(run) -> problems`` (empty: pass)."""

    name: str
    spec: LoopSpec = field(default_factory=LoopSpec)
    inject: Callable[[Loop], None] | None = None
    expect: Callable[[LoopRun], list[str]] = lambda run: []
    fast: bool = False
    #: the run may legitimately end the ALTER session early (the arm stopped safely)
    may_stop: bool = False
    #: the gateway's answered ALTER cycles at which ``inject`` runs
    at_cycle: int = FAULT_AT_CYCLE


WALL = LoopSpec(clock="wall", points=24)


def matrix() -> list[Fault]:
    return [
        Fault("none (reference)", expect=all_of(no_misses, standoff_held), fast=True),
        Fault("bit errors 1e-4, both directions", inject=line_faults("both", ber=1e-4),
              expect=recovers(3), fast=True),
        Fault("bit errors 1e-3, both directions (frames lost often: may stop safely)",
              inject=line_faults("both", ber=1e-3), expect=recovers_or_stops(3), may_stop=True),
        Fault("dropped bytes 1e-3, both directions", inject=line_faults("both", drop=1e-3),
              expect=recovers(3)),
        Fault("garbage bursts (16 B, 5 % of chunks)", inject=line_faults("both", garbage=0.05),
              expect=recovers(3)),
        Fault("duplicated frames 5 %",
              spec=LoopSpec(emulator_args=("--fault-seed", "2", "--duplicate-rate", "0.05")),
              expect=no_misses),
        Fault("port closed and reopened",
              spec=LoopSpec(emulator_args=("--reopen-at", EMULATOR_FAULT_CYCLE), relay=False),
              expect=stopped_safely(), may_stop=True),
        Fault("emulator killed and restarted (the program runs again)",
              inject=signal("emulator", "kill"), expect=relinked, may_stop=True),
        # killed well past its recording's first second (two rings: a lockstep ring may be
        # over in one), so "all but the last second" must be in the killed one's recording
        Fault("gateway SIGKILL and restart", spec=LoopSpec(rings=2),
              inject=signal("gateway", "kill"), at_cycle=480,
              expect=all_of(stopped_safely("REPLY_TIMEOUT"), gateway_relinked), may_stop=True),
        Fault("Zenoh peer lost (sensor killed)", inject=signal("sensor", "kill"),
              expect=stopped_safely(), may_stop=True),
        Fault("sensor stale (plugin stopped 2 s, wall clock)", spec=WALL,
              inject=signal("sensor", "stop", 2.0), expect=rejected_or_held("stale"),
              may_stop=True),
        Fault("sensor NaN standoff", inject=forge(set_fields(standoff_mm=float("nan")), 200, 2),
              expect=rejected("nan"), fast=True),
        Fault("sensor infinite amplitude", inject=forge(set_fields(amplitude=float("inf")), 200, 2),
              expect=rejected("inf")),
        Fault("sensor out of range (standoff 1e6 mm)",
              inject=forge(set_fields(standoff_mm=1e6), 200, 2), expect=rejected("range")),
        Fault("malformed JSON", inject=forge(lambda s: b"{not json", 200, 2),
              expect=rejected("malformed")),
        Fault("oversized (5 MB at 5 Hz)", inject=forge(oversized, 5, 3),
              expect=rejected("oversized", "size", "large")),
        Fault("deeply nested (1,500 levels in 3 KB)", inject=forge(nested, 20, 2),
              expect=rejected("depth", "nest", "malformed"), fast=True),
        Fault("from the future (+1 h)", inject=forge(future, 200, 2),
              expect=all_of(rejected("future"), standoff_held), fast=True),
        Fault("flood 20 kHz under an unknown id",
              inject=forge(lambda s: s, 20_000, 2,
                            key=f"valter/{ROBOT}/sensor/ultrasound/intruder"),
              expect=no_misses),
        Fault("impostor publisher (standoff 100 mm, valid schema)",
              inject=forge(set_fields(standoff_mm=100.0), 200, 3, signed=False),
              expect=all_of(rejected("sign", "unsigned"), standoff_held)),
        Fault("replayed old samples", inject=replay_samples, expect=rejected("replay")),
        Fault("E-stop mid-scan",
              spec=LoopSpec(emulator_args=("--estop-at", EMULATOR_FAULT_CYCLE)),
              expect=stopped_safely("ESTOP"), may_stop=True, fast=True),
        Fault("SIGSTOP gateway 200 ms (wall clock)", spec=WALL,
              inject=signal("gateway", "stop"), expect=stopped_safely(), may_stop=True),
        Fault("SIGSTOP sensor 200 ms (wall clock)", spec=WALL,
              inject=signal("sensor", "stop"), expect=recovers(3)),
        # the controller itself pauses: the replies in flight arrive while it sleeps and are
        # late by its own clock when it wakes; it must recover within its time-out (5 cycles
        # at 19200 baud, spec TIM-9), not stop
        Fault("SIGSTOP emulator 200 ms (wall clock)", spec=WALL,
              inject=signal("emulator", "stop"), expect=recovers(5)),
    ]  # fmt: skip


def run_fault(fault: Fault, tmp: Path) -> Row:
    t0 = time.monotonic()
    name = "".join(c if c.isalnum() else "-" for c in fault.name)[:40]
    injected = threading.Event()
    failures: list[str] = []
    with Loop(fault.spec, tmp, name=name) as loop:
        thread = None
        if fault.inject is not None:

            def go() -> None:
                try:
                    if loop.wait_for_alter_cycles(fault.at_cycle):
                        fault.inject(loop)
                        injected.set()
                except Exception as exc:
                    failures.append(f"the injection failed: {type(exc).__name__}: {exc}")

            thread = threading.Thread(target=go, daemon=True)
            thread.start()
        if thread is not None:  # a restart replaces a process: finish() must see the new one
            thread.join(timeout=fault.spec.timeout_s)
        run = loop.finish()
    why = fault.expect(run) + failures
    if fault.inject is not None and not injected.is_set() and not failures:
        why.append(f"the fault was never injected (run ended before cycle {fault.at_cycle})")
    problem = run.exit_problem("gateway")
    if problem and "gateway" not in fault.name:
        why.append(problem)
    problems = [recording_problem(p, run.must_hold.get(p)) for p in run.recordings]
    why += [p for p in problems if p]
    complete = not any(problems)
    capped = any(p.exists() and caps_exceeded(p) for p in run.recordings)
    if capped:
        why.append("a total-offset cap was exceeded")
    return Row(
        fault=fault.name,
        gateway_did=gateway_did(run),
        recover_cycles=recovery_cycles(run),
        cap_exceeded=capped,
        recording_complete=complete,
        passed=not why,
        why=why,
        seconds=round(time.monotonic() - t0, 1),
    )


def table(rows: list[Row]) -> str:
    cols = ("fault", "what the gateway did", "cycles to recover", "cap exceeded",
            "recording complete", "result")  # fmt: skip
    lines = ["| " + " | ".join(cols) + " |", "|---" * len(cols) + "|"]
    for r in rows:
        result = "pass" if r.passed else "FAIL: " + "; ".join(r.why)
        lines.append(
            f"| {r.fault} | {r.gateway_did} | {r.recover_cycles} | "
            f"{'yes' if r.cap_exceeded else 'no'} | {'yes' if r.recording_complete else 'no'} "
            f"| {result} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.faults", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--only", action="append", default=[], metavar="TEXT",
                   help="run only rows whose name contains TEXT (repeatable)")  # fmt: skip
    p.add_argument("--fast", action="store_true", help="only the rows `make test` runs")
    p.add_argument("--json", type=Path, help="write the rows as JSON to FILE")
    p.add_argument("--doc", type=Path, help="replace the matrix section of FILE (a .md)")
    p.add_argument("--keep", type=Path, metavar="DIR",
                   help="run in DIR (created if absent) and keep each row's programs, logs "
                        "(ROW-NAME.log, a restarted process's ROW-NAME-2.log) and recordings "
                        "there; by default a temporary folder, removed at the end")  # fmt: skip
    args = p.parse_args(argv)
    faults = [f for f in matrix() if (not args.fast or f.fast)]
    if args.only:
        faults = [f for f in faults if any(t.lower() in f.name.lower() for t in args.only)]
    if not faults:
        p.error("no row matches")
    rows: list[Row] = []
    with contextlib.ExitStack() as stack:
        if args.keep is not None:
            args.keep.mkdir(parents=True, exist_ok=True)
            tmp = args.keep
        else:
            tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="valter-faults-")))
        for fault in faults:
            row = run_fault(fault, tmp)
            print(f"{'pass' if row.passed else 'FAIL'}  {row.fault}  ({row.seconds} s)"
                  + ("" if row.passed else "  " + "; ".join(row.why)),
                  file=sys.stderr, flush=True)  # fmt: skip
            rows.append(row)
    text = table(rows)
    print(text)
    if args.json:
        args.json.write_text(json.dumps([vars(r) for r in rows], indent=2) + "\n")
    if args.doc:
        write_doc(args.doc, text)
    return 0 if all(r.passed for r in rows) else 1


BEGIN, END = (
    "<!-- fault matrix: begin (python -m bench.faults --doc) -->",
    "<!-- fault matrix: end -->",
)


def write_doc(path: Path, text: str, begin: str = BEGIN, end: str = END) -> None:
    """Replace the text between the markers ``begin`` and ``end`` of ``path`` (appended
    with the markers when they are not there yet)."""
    old = path.read_text() if path.exists() else ""
    block = f"{begin}\n{text}\n{end}"
    if begin in old and end in old:
        new = old[: old.index(begin)] + block + old[old.index(end) + len(end) :]
    else:
        new = old.rstrip() + "\n\n" + block + "\n"
    path.write_text(new)


if __name__ == "__main__":
    sys.exit(main())
