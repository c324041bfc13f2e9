"""``valter conformance``: check a controller or a host against protocols/val2-alter.md.

``--role controller``: the suite plays the host against the controller under test on
PORT; the controller must run the suite's program (``--print-program``; for
valter-emulator: ``--program FILE --execute conform``), whose seven external ALTER
sessions the suite answers, probes and lets time out. ``--role host``: the suite plays the
controller against the host under test (valter-gateway or anyone's): five back-to-back
sessions at the announced cycle, a probe session, a link restart. Both directions are held
to the wire time of the rate (8N1). Each check cites its spec rule; a check during which
this machine stalled (valter.stall) is reported as ``stalled``, not as a failure; every
check of the role is listed, one the run never reached as ``not-run`` with the reason.
Both ends must run at the same --baud (the check line_rate names a mismatch it measures).
A device on this same machine (valter-emulator, valter-gateway) needs --realtime-priority
as well: the suite cannot see another process starved on a loaded machine.
protocols/conformance.md explains every check and how to read a failure.

Exit codes: 0 every required check passed; 1 a required check failed (the table and the
JUnit/JSON name its rule), the port failed, or the --junit file could not be written
(the table or JSON is printed first); 2 bad usage (including a --junit path that is a
folder or in no folder); 3 nothing failed but some required check could not be judged
(host stalled, or the run never reached it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    from valter.protocol.timing import BAUD_RATES, DEFAULT_BAUD

    p = subparsers.add_parser(
        "conformance",
        help="run the protocol conformance suite against a controller or a host",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--role",
        choices=("controller", "host"),
        help="what the device under test is: a controller (the suite plays the host) or a "
        "host (the suite plays the controller)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--port",
        metavar="DEVICE_OR_URL",
        help="the line to the device under test: /dev/ttyUSB0, a pty path, socket://HOST:PORT, "
        "rfc2217://HOST:PORT",
    )
    where.add_argument(
        "--pty-link",
        metavar="PATH",
        type=Path,
        help="create a pty and point PATH at it; the device under test opens PATH",
    )
    p.add_argument(
        "--baud",
        type=int,
        default=DEFAULT_BAUD,
        help=f"line rate, one of {', '.join(map(str, BAUD_RATES))} (default {DEFAULT_BAUD})",
    )
    p.add_argument(
        "--only",
        choices=("link", "session", "timing"),
        action="append",
        help="run and count only the checks of this area (repeatable; default all)",
    )
    p.add_argument("--junit", metavar="FILE", type=Path, help="write JUnit XML here")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument(
        "--no-pacing",
        action="store_true",
        help="do not hold the line to the rate's wire time (a fast link, e.g. 4 ms cycles)",
    )
    p.add_argument(
        "--start-wait-s",
        type=float,
        default=30.0,
        help="controller role: how long to wait for the first ALTER_START (default 30)",
    )
    p.add_argument(
        "--last-session",
        choices=("timeout", "version"),
        default="timeout",
        help="controller role: end the last session by falling silent (the time-out rule, "
        "CYC-5; default) or by sending ERROR VERSION (VER-4); either stops the program",
    )
    p.add_argument(
        "--cycles",
        type=int,
        default=56,
        help="host role: CYCLE_REQUESTs per clean session (default 56: the five sessions "
        "carry more than 256 messages, so sequence numbers wrap)",
    )
    p.add_argument(
        "--cycle-ms",
        type=float,
        default=28.0,
        help="host role: the cycle the suite announces and keeps, 1..65.535 ms (default 28; "
        "e.g. 4 with --no-pacing on a fast link)",
    )
    p.add_argument(
        "--stall-threshold-ms",
        type=float,
        default=3.0,
        help="a gap this long in the stall monitor's 0.5 ms wake-ups is a host stall (default 3)",
    )
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        metavar="PRIO",
        help="run the suite under SCHED_FIFO at PRIO (1-99; needs root, CAP_SYS_NICE or an "
        "rtprio limit): on a busy test PC the suite then keeps its own schedule; 0: the "
        "normal scheduler (default)",
    )
    p.add_argument("--verbose", action="store_true", help="print each verdict as it is reached")
    p.add_argument(
        "--print-program",
        action="store_true",
        help="print the VAL-II program the controller under test must run, and exit",
    )
    p.set_defaults(func=run)


def _usage(message: str) -> int:
    print(f"valter conformance: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from valter.conformance.line import Line, LineError
    from valter.conformance.program import PROGRAM
    from valter.conformance.report import Report
    from valter.conformance.suite import AREAS
    from valter.protocol.timing import BAUD_RATES

    if args.print_program:
        sys.stdout.write(PROGRAM)
        return 0
    if args.role is None:
        return _usage("--role controller|host is required")
    if args.port is None and args.pty_link is None:
        return _usage("give --port DEVICE_OR_URL or --pty-link PATH")
    if args.baud not in BAUD_RATES and not args.no_pacing:
        return _usage(
            f"--baud {args.baud}; allowed {', '.join(map(str, BAUD_RATES))} "
            "(or any rate with --no-pacing)"
        )
    if not 8 <= args.cycles <= 10000:
        return _usage(f"--cycles {args.cycles}; allowed 8..10000")
    if not 1.0 <= args.cycle_ms <= 65.535:
        return _usage(f"--cycle-ms {args.cycle_ms}; allowed 1..65.535")
    if not args.stall_threshold_ms >= 1.5:
        return _usage(f"--stall-threshold-ms {args.stall_threshold_ms}; allowed >= 1.5")
    if not args.start_wait_s > 0:
        return _usage(f"--start-wait-s {args.start_wait_s}; must be > 0")
    if not 0 <= args.realtime_priority <= 99:
        return _usage(f"--realtime-priority {args.realtime_priority}; allowed 0..99")
    if args.junit is not None:
        from valter.argv import check_output_file

        try:
            check_output_file(args.junit, "--junit")
        except ValueError as exc:
            return _usage(str(exc))
    areas = tuple(args.only) if args.only else AREAS
    if args.realtime_priority:
        from valter.realtime import RealtimeError, apply

        try:
            apply(args.realtime_priority, ())
        except RealtimeError as exc:
            print(f"valter conformance: {exc}", file=sys.stderr)
            return 1
    try:
        line = Line(args.baud, port=args.port, pty_link=args.pty_link, paced=not args.no_pacing)
    except ValueError as exc:  # a malformed URL, or a pty link that may not be replaced
        return _usage(str(exc))
    except LineError as exc:
        print(f"valter conformance: {exc}", file=sys.stderr)
        return 1
    report = Report(args.role, line.path, args.baud)
    common = {
        "areas": areas,
        "stall_threshold_s": args.stall_threshold_ms / 1e3,
        "verbose": args.verbose,
    }
    try:
        if args.role == "controller":
            from valter.conformance.as_host import HostRole

            role = HostRole(
                line, report, start_wait_s=args.start_wait_s, last=args.last_session, **common
            )
        else:
            from valter.conformance.as_controller import ControllerRole

            role = ControllerRole(
                line, report, cycles=args.cycles, cycle_s=args.cycle_ms / 1e3, **common
            )
        role.run()
    except LineError as exc:
        print(f"valter conformance: {exc}", file=sys.stderr)
        return 1
    finally:
        line.close()
    report.notes += role.notes()
    stalls = role.stalls.summary()
    report.figures["host_stalls"] = {
        "count": stalls.count,
        "worst_ms": 1e3 * stalls.worst_s,
        "total_ms": 1e3 * stalls.total_s,
        "threshold_ms": 1e3 * stalls.threshold_s,
    }
    report.figures["line"] = {
        "bytes_sent": line.sent_bytes,
        "bytes_received": line.received_bytes,
        "paced": bool(line.byte_s),
    }
    print(report.to_json() if args.json else report.table(), flush=True)
    if args.junit is not None:
        try:
            args.junit.write_text(report.junit())
        except OSError as exc:  # checked before the run; a full disk shows only now
            print(f"valter conformance: --junit {args.junit}: {exc.strerror}", file=sys.stderr)
            return 1
    return report.exit_code()
