"""``valter demo``: the seed's experiment end to end, with no hardware and no configuration.

The emulated VAL-II controller (``valter-emulator`` on a pty) runs the ring scan of an
upright cylinder (uniformly spaced circles scanned in alternating directions, a VAL-II
program with external ALTER); the simulated ultrasound probe (``valter-sensor-ultrasound``)
measures the TRUE cylinder, which is 3 mm off and 1 degree tilted from the model the path
was planned on; the gateway (``valter-gateway``) corrects the path every 28 ms cycle from
the probe's standoff and the surface it estimates from the standoffs (the single-element
probe measures no tilt: docs/sensing.md 1.1). All three are separate processes joined by a
Zenoh peer session on loopback. The scan runs twice: with ALTER corrections, and with the
gateway answering zero (the uncorrected error). Writes DIR (default ``demo-out/``; new,
empty, or a previous demo's): the MCAP recording of each run, the report's plots, the
program that ran, and ``summary.json``.

The run is authenticated as a real deployment would be (docs/security.md): ``valter keys
init`` writes DIR/keys/ (kept and reused by later runs into DIR), every process joins
Zenoh with its own role's mutual-TLS config and access control, and the probe signs each
sample, which the gateway checks. The serial line is a pty behind a symlink named once
per run, so nothing can reach a later run's pty through it.

Exit codes: 0 the demo ran (figures in summary.json; also when stdout has gone by the end),
1 a process failed (its output is shown), 2 bad usage, 128 + N stopped by signal N (SIGINT,
SIGTERM, SIGHUP). Every process the demo started is stopped when it ends, whatever ends it;
if the demo itself is killed, the kernel stops them (each child dies with its parent).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from valter.argv import check_out_folder
from valter.children import Stopped, signals_raise
from valter.cli.demo_processes import DemoError, one_run
from valter.cli.demo_report import evaluate, inspect, report, table
from valter.cli.demo_scenario import (
    PLANTED_FLAWS,
    deployment_keys,
    gateway_key_args,
    write_scenario,
)
from valter.entry import report_of_done_work

DEFAULT_OUT = Path("demo-out")
#: what the scenario allows: the true cylinder's displacement (mm) and tilt (degrees)
MAX_OFFSET_MM = 20.0
MAX_TILT_DEG = 10.0
#: the probe's range noise the scenario allows (mm, one standard deviation)
MAX_NOISE_MM = 5.0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run the seed's cylinder scan end to end (emulator + ultrasound + gateway)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (demo-out/)")
    p.add_argument(
        "--clock",
        choices=("lockstep", "wall"),
        default="lockstep",
        help="lockstep (default): as fast as the processes go, deterministic; wall: real time",
    )
    p.add_argument("--rings", type=int, default=4, help="circles in the scan (default 4)")
    p.add_argument(
        "--offset-mm", type=float, default=3.0, help="true cylinder off its model along X (3)"
    )
    p.add_argument(
        "--tilt-deg", type=float, default=1.0, help="true cylinder tilt about WORLD Y (1)"
    )
    p.add_argument(
        "--bump-mm",
        type=float,
        default=0.0,
        metavar="MM",
        help="a raised-cosine bump this high, 40 mm across, on the true rod's third ring at "
        "30 deg (docs/sensing.md; default 0: none)",
    )
    p.add_argument("--seed", type=int, default=1, help="sensor noise seed (default 1)")
    p.add_argument(
        "--baud",
        type=int,
        choices=(9600, 19200, 38400),
        default=38400,
        help="line rate (default 38400, where all six joints fit in each request)",
    )
    p.add_argument(
        "--feedback-joints",
        type=int,
        default=6,
        metavar="N",
        help="joint angles per CYCLE_REQUEST, 0..6 (default 6; 6 needs --baud 38400): the "
        "gateway's surface estimate pairs each sample with the pose computed from them, and "
        "with 2 the joints it extrapolates are millimetres off while ALTER turns the wrist",
    )
    p.add_argument(
        "--noise-mm", type=float, default=0.02, help="probe range noise, mm, 0..5 (default 0.02)"
    )
    p.add_argument(
        "--dropout", type=float, default=0.0, help="probability of a lost echo, 0..1 (default 0)"
    )
    p.add_argument(
        "--reply-lead",
        type=int,
        default=None,
        metavar="L",
        help="cycles from a request to the cycle its reply applies in, 1..4 (default: the "
        "emulator's, the smallest the line allows)",
    )
    p.add_argument(
        "--estimator",
        choices=("auto", "none", "cylinder"),
        default="auto",
        help="the gateway's surface estimator (docs/sensing.md; default auto: cylinder)",
    )
    p.add_argument("--skip-uncorrected", action="store_true", help="run only the corrected scan")
    p.set_defaults(func=run)


def check_args(args: argparse.Namespace) -> str | None:
    """The first bad argument, as a one-line message, or None."""
    if not 1 <= args.rings <= 50:
        return f"--rings {args.rings}; allowed: 1..50"
    if not (math.isfinite(args.offset_mm) and abs(args.offset_mm) <= MAX_OFFSET_MM):
        return f"--offset-mm {args.offset_mm}; allowed: a finite number in [-20, 20] mm"
    if not (math.isfinite(args.tilt_deg) and abs(args.tilt_deg) <= MAX_TILT_DEG):
        return f"--tilt-deg {args.tilt_deg}; allowed: a finite number in [-10, 10] degrees"
    if not (math.isfinite(args.bump_mm) and abs(args.bump_mm) <= 5.0):
        return f"--bump-mm {args.bump_mm}; allowed: a finite number in [-5, 5] mm"
    if not 0 <= args.seed < 2**32:
        return f"--seed {args.seed}; allowed: 0..4294967295"
    if not (math.isfinite(args.noise_mm) and 0 <= args.noise_mm <= MAX_NOISE_MM):
        return f"--noise-mm {args.noise_mm}; allowed: a finite number in [0, {MAX_NOISE_MM:g}] mm"
    if not 0 <= args.dropout <= 1:  # also refuses nan
        return f"--dropout {args.dropout}; allowed: a probability in [0, 1]"
    line = _line_problem(args)
    if line:
        return line
    out: Path = args.out
    try:  # a previous demo's marks: it replaces its own files, never someone else's
        check_out_folder(out, (out / "keys" / "deployment.json", out / "summary.json"))
    except ValueError as exc:
        return str(exc)
    return None


def _line_problem(args: argparse.Namespace) -> str | None:
    """Why ``--feedback-joints`` and ``--reply-lead`` do not fit ``--baud`` (the
    emulator's rules: protocols/val2-alter.md TIM-5), or None."""
    from valter.protocol.timing import budget, check_fits

    if not 0 <= args.feedback_joints <= 6:
        return f"--feedback-joints {args.feedback_joints}; allowed: 0..6"
    if args.reply_lead is not None and not 1 <= args.reply_lead <= 4:
        return f"--reply-lead {args.reply_lead}; allowed: 1..4 cycles"
    try:
        line = budget(args.baud, feedback_joints=args.feedback_joints, reply_lead=args.reply_lead)
        check_fits(line)
    except ValueError as exc:
        return f"--baud {args.baud} --feedback-joints {args.feedback_joints}: {exc}"
    return None


def run(args: argparse.Namespace) -> int:
    problem = check_args(args)
    if problem:
        print(f"valter demo: {problem}", file=sys.stderr)
        return 2
    try:
        with signals_raise():
            return _run(args)
    except Stopped as stop:
        print(f"valter demo: {stop}; every process it started is stopped", file=sys.stderr)
        return 128 + stop.signum


def _run(args: argparse.Namespace) -> int:
    from valter.security.keystore import KeystoreError

    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
        keys = deployment_keys(out)
    except (OSError, KeystoreError) as exc:
        print(f"valter demo: --out {out}: {exc}", file=sys.stderr)
        return 2
    try:
        scenario = write_scenario(out, args)
        scenario["keys"] = keys
        scenario["gateway_keys"] = gateway_key_args(keys)
        with_alter = one_run("with-alter", scenario, args, correct=True, total=None)
        report(out / "with-alter.mcap", out / "plots-with-alter")
        without = None
        if not args.skip_uncorrected:
            without = one_run(
                "without-alter", scenario, args, correct=False, total=with_alter["cycles"]
            )
            report(out / "without-alter.mcap", out / "plots-without-alter")
        truth = {k: evaluate(out, k, scenario, args) for k in ("with-alter", "without-alter")
                 if k == "with-alter" or without}  # fmt: skip
        flaws = inspect(out)
    except DemoError as exc:
        print(f"valter demo: {exc}", file=sys.stderr)
        return 1
    summary = {
        "cycles": with_alter["cycles"],
        "misses": with_alter["misses"],
        "latency_p50_ms": with_alter.get("latency_p50_ms"),
        "latency_p99_ms": with_alter.get("latency_p99_ms"),
        "standoff_rms_mm_with_alter": with_alter["standoff_rms_mm"],
        "standoff_max_mm_with_alter": with_alter["standoff_max_mm"],
        "standoff_rms_mm_without_alter": without["standoff_rms_mm"] if without else None,
        "standoff_max_mm_without_alter": without["standoff_max_mm"] if without else None,
        "standoff_rms_mm_with_alter_after_1s": with_alter.get("standoff_rms_mm_settled"),
        "gateway_misses": with_alter.get("gateway_misses"),  # its own deadline: a diagnostic
        "misses_by_class": with_alter.get("misses_by_class"),
        "samples_accepted": with_alter.get("samples_accepted"),
        "samples_rejected": with_alter.get("samples_rejected"),
        "zenoh_refused": with_alter.get("zenoh_refused"),
        "zenoh": "mutual TLS and access control (keys/)",
        "sample_signatures_checked": bool(scenario["gateway_keys"]),
        "clock": args.clock,
        "true_offset_mm": args.offset_mm,
        "true_tilt_deg": args.tilt_deg,
        "true_bump_mm": args.bump_mm,
        "total_caps": scenario["caps"],
        "program": scenario["program"].name,
        "truth": truth,
        "flaws_planted": PLANTED_FLAWS,
        "flaws_found": flaws,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    with report_of_done_work("valter demo"):  # the figures are in summary.json
        print(table(summary))
        print("\nflaws planted:")
        for f in PLANTED_FLAWS:
            print("  " + json.dumps(f))
        print(f"flaws found by the C-scan ({out}/cscan/):")
        for f in flaws:
            print("  " + json.dumps(f))
        print(f"\nwrote {out}/: summary.json, {scenario['program'].name}, *.mcap, plots-*/, cscan/")
    return 0
