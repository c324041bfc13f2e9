"""``valter-emulator``: the VAL-II controller and PUMA 560 emulator as a process.

Parses the command line into :class:`emulator.options.EmulatorOptions`, builds the
emulator from them (:func:`emulator.setup.build`) and runs its cycle loop
(:class:`emulator.runner.Emulator`) until a signal (or, with ``--exit-when-done``, the end
of the program). docs/emulator.md describes every option; protocols/val2-alter.md is the
wire contract. Numeric flags are declared with :mod:`valter.schema` kinds: NaN, infinite
and out-of-range values are usage errors (exit 2) naming the flag and what is allowed.

Exit codes: 0 normal end (signal, or the program completed with ``--exit-when-done``),
1 runtime failure (a program error with ``--exit-when-done``, a port or Zenoh failure,
stdout that can no longer be written), 2 bad usage. With ``--exit-when-done`` the
emulator waits up to 5 s for the host to acknowledge what was sent; a host that has gone
does not change the exit code (the summary says ``"flushed": false``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from emulator.faults import LineFaultRates
from emulator.offset import AlterLimits
from emulator.options import EmulatorOptions
from valter.argv import OneLineParser, add_field, join_negative_vectors
from valter.bus.config import add_zenoh_arguments
from valter.entry import EXIT_FAILURE, entry_point
from valter.protocol.timing import BAUD_RATES, DEFAULT_BAUD
from valter.realtime import CPUS, PRIORITY
from valter.schema import Float, Int, Vector, fields_of

DESCRIPTION = """\
Emulate a Unimation VAL-II controller with a PUMA 560 for external ALTER over DDCMP
(protocols/val2-alter.md). The serial port carries the wire protocol; the terminal port
runs the VAL-II monitor (LOAD, EXECUTE, ABORT, WHERE, STATUS, SPEED; prompt '.').
The first line on stdout is one JSON object with the port paths and the pid."""

EPILOG = """\
clocks:
  wall      28 ms cycles on absolute monotonic deadlines from the start; the lateness
            of every cycle is measured (summary, and a 'late_cycle' event beyond one cycle)
  lockstep  virtual time, cycle * 28 ms: while ALTER is active cycle j+1 runs as soon as
            the reply due for it has arrived, or after --lockstep-grace wall seconds (a
            miss); without ALTER a running program runs at once once the link has
            acknowledged everything sent; DDCMP timers run on virtual time, so two runs
            with the same inputs are identical byte for byte

faults (deterministic with --fault-seed; rates are per DDCMP frame written to the serial
port, 0..1):
  --drop-rate, --corrupt-rate (one bit of one byte flipped), --duplicate-rate (frame
  written twice), --delay-rate with --delay-ms (the line holds that frame and everything
  after it), --mute-at/--mute-cycles (no bytes sent, all received bytes discarded),
  --estop-at (E-stop: ERROR ESTOP, ALTER_END ABORT), --reopen-at (close the serial port
  and open it again: a new pty behind --pty-link; the link restarts with STRT)

exit codes: 0 ok (signal, or the program completed with --exit-when-done); 1 runtime
failure (program error with --exit-when-done, port or Zenoh failure, stdout closed); 2 bad
usage (a bad flag value, a program that does not parse, a --pty-link path that exists)"""


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="valter-emulator",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ports = parser.add_argument_group("ports")
    where = ports.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--pty", action="store_true", help="create the serial port and the terminal as ptys"
    )
    where.add_argument(
        "--port",
        metavar="DEVICE_OR_URL",
        help="use a real serial port (/dev/ttyS0) or a pyserial URL (socket://host:port, "
        "rfc2217://host:port, loop://); the terminal is still a pty",
    )
    ports.add_argument(
        "--pty-link",
        metavar="PATH",
        help="keep a symlink PATH to the current serial pty (moved when the port reopens, "
        "removed at exit); PATH must not exist yet: an existing file is never replaced",
    )
    ports.add_argument(
        "--baud",
        type=int,
        choices=BAUD_RATES,
        default=DEFAULT_BAUD,
        help=f"line rate (default {DEFAULT_BAUD}); sets the reply lead and the DDCMP REP "
        "timer, and in wall mode on a pty paces written bytes at 10 bits per byte",
    )
    ports.add_argument(
        "--no-pacing", action="store_true", help="write bytes to the pty as fast as it takes them"
    )

    clock = parser.add_argument_group("clock")
    clock.add_argument("--clock", choices=("wall", "lockstep"), default="wall")
    add_field(
        clock,
        "--realtime-priority",
        PRIORITY,
        "SCHED_FIFO priority 1-99 for the controller loop, as a real controller's clock is "
        "hard real time (needs root, CAP_SYS_NICE or an rtprio limit; exit 1 if refused); "
        "0: the normal scheduler",
        default=0,
        metavar="PRIO",
    )
    add_field(
        clock,
        "--cpus",
        CPUS,
        "CPUs the controller loop may run on, comma-separated (empty: all)",
        default=(),
        metavar="N,...",
    )
    add_field(
        clock,
        "--lockstep-grace",
        Float(0.001, 3600.0, "s"),
        "lockstep: wall seconds to wait for a due reply before the cycle counts as a miss",
        default=2.0,
        metavar="S",
    )

    program = parser.add_argument_group("controller")
    program.add_argument("--program", metavar="FILE.v2", help="load this program file at start")
    program.add_argument(
        "--execute", metavar="NAME", help="execute program NAME once the link is up"
    )
    add_field(
        program,
        "--tool",
        Vector(6, -10_000.0, 10_000.0, "mm, degrees"),
        "TOOL transform X,Y,Z,O,A,T of the tool point relative to the flange",
        metavar="X,Y,Z,O,A,T",
    )
    program.add_argument(
        "--no-wrist-limits", action="store_true", help="remove the limits of joints 4-6"
    )
    program.add_argument(
        "--tool-frame-flaw",
        action="store_true",
        help="resolve TOOL-mode ALTER data in the tool frame as it was when ALTER started "
        "(the historical VAL-II behaviour; off by default)",
    )
    add_field(
        program,
        "--speed",
        Float(0.001, 100.0, "percent"),
        "monitor speed",
        default=100.0,
        metavar="PERCENT",
    )
    program.add_argument(
        "--exit-when-done",
        action="store_true",
        help="exit after the first program ends and the link has flushed (or 5 s passed): 0 "
        "completed or aborted, 1 error",
    )

    alter = parser.add_argument_group("external ALTER (announced in ALTER_START)")
    add_field(
        alter,
        "--timeout-cycles",
        Int(0, 255, "cycles"),
        "consecutive missing replies tolerated before REPLY_TIMEOUT (default: the smallest, "
        "at least 3, that survives one corrupted or lost request at --baud and "
        "--feedback-joints, spec TIM-9: with up to 2 feedback joints 26 at 9600, 5 at 19200, "
        "3 at 38400; more joints make longer requests and need more)",
        metavar="N",
    )
    add_field(
        alter,
        "--feedback-joints",
        Int(0, 6),
        "joint angles per CYCLE_REQUEST, round-robin",
        default=2,
        metavar="N",
    )
    add_field(
        alter,
        "--reply-lead",
        Int(1, 4, "cycles"),
        "cycles between a request and the cycle its reply is applied in (default: the "
        "smallest that leaves the host 5 ms at --baud)",
        metavar="L",
    )
    limits = {plan.name: plan for plan in fields_of(AlterLimits)}  # the wire's ranges
    for flag, name in (
        ("--step-limit-mm", "step_mm"),
        ("--step-limit-deg", "step_deg"),
        ("--total-limit-mm", "total_mm"),
        ("--total-limit-deg", "total_deg"),
    ):
        plan = limits[name]
        add_field(
            alter, flag, plan.kind, plan.doc, default=plan.default, metavar=plan.kind.unit.upper()
        )

    truth = parser.add_argument_group("ground truth over Zenoh (valter/<robot>/sim/truth)")
    truth.add_argument(
        "--robot", default="puma", help="robot name in the Zenoh keys (default puma)"
    )
    truth.add_argument("--no-truth", action="store_true", help="run without Zenoh")
    zenoh_group = add_zenoh_arguments(parser, "zenoh session of the ground truth")
    zenoh_group.add_argument(
        "--insecure", action="store_true",
        help="start even when the Zenoh session is open to the network without "
        "authentication (a listener beyond loopback, multicast scouting: docs/security.md)",
    )  # fmt: skip

    faults = parser.add_argument_group("fault injection (see below)")
    add_field(faults, "--fault-seed", Int(), "random seed", default=0, metavar="SEED")
    rates = {plan.name: plan for plan in fields_of(LineFaultRates)}
    for name in ("drop", "corrupt", "duplicate", "delay"):
        plan = rates[name]
        add_field(faults, f"--{name}-rate", plan.kind, plan.doc, default=plan.default, metavar="P")
    add_field(
        faults,
        "--delay-ms",
        Float(0.0, 60_000.0, "ms"),
        "delay of a delayed frame",
        default=50.0,
        metavar="MS",
    )
    cycle = Int(1, 10**8, "cycle")
    add_field(faults, "--mute-at", cycle, "first cycle of the mute", metavar="CYCLE")
    add_field(faults, "--mute-cycles", cycle, "length of the mute, cycles", default=10, metavar="N")
    add_field(faults, "--estop-at", cycle, "cycle of the E-stop", metavar="CYCLE")
    add_field(faults, "--reopen-at", cycle, "cycle the serial port reopens", metavar="CYCLE")
    breaks = parser.add_argument_group("rule-breaking faults (protocols/conformance.md)")
    add_field(
        breaks, "--break-wrong-cycle", Int(1, 10**8),
        "the N-th CYCLE_REQUEST carries cycle + 1 (breaks CYC-1)", metavar="N",
    )  # fmt: skip
    breaks.add_argument(
        "--break-drop-acks", action="store_true",
        help="never put a separate ACK on the line (breaks LNK-15, LNK-11)",
    )  # fmt: skip
    add_field(
        breaks, "--break-late-first-request", Float(1.0, 60_000.0, "ms"),
        "hold each session's first CYCLE_REQUEST this long (breaks TIM-6)", metavar="MS",
    )  # fmt: skip
    breaks.add_argument(
        "--break-version-1", action="store_true",
        help="send every ALTER_START in the 17-byte form of val2-alter/1, without its version "
        "byte: a version-1 controller, which a host must refuse with ERROR VERSION (VER-3)",
    )  # fmt: skip

    out = parser.add_argument_group("output")
    out.add_argument(
        "--json-events",
        action="store_true",
        help="one JSON line per notable event on stdout (link, ALTER, errors, program end, "
        "summary)",
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> EmulatorOptions:
    """The options of the command line ``argv`` (default: sys.argv); usage errors exit 2."""
    parser = build_parser()
    args = parser.parse_args(join_negative_vectors(sys.argv[1:] if argv is None else argv))
    if args.execute and not args.program:
        parser.error("--execute NAME needs --program FILE.v2")
    if args.pty_link and not args.pty:
        parser.error("--pty-link needs --pty")
    if args.no_truth and (args.zenoh_config or args.connect or args.listen):
        parser.error("--no-truth excludes --zenoh-config, --connect and --listen")
    return EmulatorOptions.from_namespace(args)


@entry_point("valter-emulator")
def main(argv: Sequence[str] | None = None) -> int:
    from emulator.setup import SetupError, build
    from valter.realtime import RealtimeError, apply

    options = parse_args(argv)
    try:
        emulator = build(options)
    except SetupError as exc:
        print(f"valter-emulator: {exc}", file=sys.stderr)
        return exc.exit_code
    try:
        # after Zenoh is open (its threads stay on the normal scheduler)
        apply(options.realtime_priority, options.cpus)
    except RealtimeError as exc:
        emulator.close()
        print(f"valter-emulator: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    return emulator.run()


if __name__ == "__main__":
    sys.exit(main())
