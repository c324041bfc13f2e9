"""``valter-gateway``: the host daemon of VAL-II external ALTER (docs/gateway.md).

Exit codes: 0 clean stop (signal, ``--sessions`` or ``--duration-s`` reached; with
``--replay``: every reply reproduced), 1 runtime failure (with ``--replay``: a reply
differs, the first difference is printed; a port refused for good, gateway.port, its
reason the last line on stderr), 2 bad usage or configuration.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys

from gateway.config import ConfigError, add_arguments, config_from_args
from valter.argv import OneLineParser, check_output_file, join_negative_vectors
from valter.entry import entry_point

EPILOG = """\
Every option is also a TOML key of --config (same name with underscores); flags override
the file; unknown keys and bad values are refused naming the key, the value and what is
allowed.

Zenoh's refusals: when its Zenoh config authenticates or has access control, the gateway
points descriptor 1 (Zenoh's log) at an in-memory file that a child process
(python -m valter.bus.refusal_tap) counts; the gateway's own output (--json-summary) still
goes to standard output. docs/security.md, "What Zenoh refused".

Exit codes: 0 clean stop (SIGINT/SIGTERM end ALTER and flush the recording; --sessions or
--duration-s reached) or, with --replay, every recorded reply reproduced; 1 runtime
failure (among them a port another process holds: it is opened exclusively; a raw
/dev/pts/N that is absent or hung up, as its number goes to the next pty: give the
emulator's --pty-link PATH, which is reopened) or, with --replay, a reply that differs;
2 bad usage or configuration.
"""


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="valter-gateway",
        description="Answer every VAL-II ALTER cycle on PORT with corrections from the "
        "Zenoh sensor streams, through the paper's command generator; record to MCAP.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--config", metavar="FILE", help="TOML file with any of the options")
    parser.add_argument(
        "--replay",
        metavar="RUN.mcap",
        help="rerun the correction on a recording and check every reply is reproduced",
    )
    parser.add_argument(
        "--json-summary",
        action="store_true",
        help="print one JSON line at exit: cycles, misses by class, latency percentiles, "
        "standoff error statistics, samples refused by reason, and zenoh_refused: what "
        "Zenoh's own authentication and access control refused (docs/security.md)",
    )
    parser.add_argument(
        "--log-level",
        default="WARNING",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="log level on stderr (default WARNING)",
    )
    parser.add_argument(
        "--insecure",
        action="store_true",
        help="start even though the Zenoh session is open to the network without "
        "authentication (a listener beyond loopback, multicast scouting, gossip over an "
        "unauthenticated link off the host: docs/security.md); refused otherwise",
    )
    add_arguments(parser)
    return parser


def _is_mcap(path: str) -> bool:
    """True if ``path`` is a file that starts with the MCAP magic (so a failure to read it
    is damage, exit 1, not a wrong argument, exit 2)."""
    try:
        with open(path, "rb") as f:
            return f.read(5) == b"\x89MCAP"
    except OSError:
        return False


def _replay(path: str, as_json: bool) -> int:
    from gateway.replay import replay

    try:
        result = replay(path)
    except (OSError, ValueError, ConfigError) as exc:
        print(f"valter-gateway: --replay {path}: {exc}", file=sys.stderr)
        return 1 if _is_mcap(path) else 2  # a damaged recording is a runtime problem
    if as_json:
        print(
            json.dumps(
                {
                    "replies": result.replies,
                    "sessions": result.sessions,
                    "reproduced": result.ok,
                    "first_difference": result.first_difference,
                    "truncated": result.truncated,
                    "missing": result.missing,
                    "recorded": result.recorded,
                }
            )
        )
    elif result.ok:
        cut = " (the recording was cut short: later replies may be absent)"
        print(
            f"reproduced all {result.replies} recorded replies of {result.sessions} ALTER "
            f"sessions{cut if result.truncated else ''}"
        )
    elif result.missing:
        print(
            f"NOT reproduced: the recording lacks {result.missing} of the replies the gateway "
            f"wrote ({result.replies} compared"
            + (f"; first difference: {result.first_difference}" if result.first_difference else "")
            + ")"
        )
    else:
        print(f"NOT reproduced: {result.first_difference or 'no replies recorded'}")
    return 0 if result.ok else 1


def _verifier(keystore: str):
    """The sample verifier of ``keystore`` (None when empty); ValueError saying why not."""
    if not keystore:
        return None
    try:
        from valter.security.verify import SampleVerifier
    except ImportError as exc:
        raise ValueError(f"keystore {keystore!r}: no sample verification ({exc})") from None
    try:
        return SampleVerifier.from_keystore(keystore)
    except (OSError, ValueError) as exc:
        raise ValueError(f"--keystore {keystore}: {exc}") from None


def _outputs(config) -> tuple[tuple[str, str], ...]:
    """The flags of the files the gateway writes, with their paths ("" when not given)."""
    return (("--record", config.record), ("--timing-log", config.timing_log))


def _output_problem(config) -> str | None:
    """Why ``--record`` or ``--timing-log`` cannot be written (a folder, a missing folder,
    a file that will not open), or None: said at start, not as a traceback later."""
    for flag, path in _outputs(config):
        if path:
            try:
                check_output_file(path, flag)
            except ValueError as exc:
                return str(exc)
    return None


def _event_loop() -> asyncio.AbstractEventLoop:
    try:
        import uvloop
    except ImportError:
        return asyncio.new_event_loop()
    return uvloop.new_event_loop()


@entry_point("valter-gateway")
def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(join_negative_vectors(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(level=args.log_level, format="valter-gateway %(levelname)s %(message)s")
    if args.replay:
        return _replay(args.replay, args.json_summary)
    try:
        config = config_from_args(args)
    except ConfigError as exc:
        print(f"valter-gateway: {exc}", file=sys.stderr)
        return 2
    if not config.port:
        print(
            "valter-gateway: no port; give --port PORT or `port` in --config (without a "
            "controller: --port pty://LINK, a pty of the gateway's own)",
            file=sys.stderr,
        )
        return 2
    problem = _output_problem(config)
    if problem:
        print(f"valter-gateway: {problem}", file=sys.stderr)
        return 2
    try:
        verifier = _verifier(config.keystore)
    except ValueError as exc:
        print(f"valter-gateway: {exc}", file=sys.stderr)
        return 2
    from valter.allocator import limit_arenas

    limit_arenas()  # before Zenoh's threads exist (valter.allocator)
    from gateway.loop import Gateway, zenoh_config
    from valter.bus import refusal_tap
    from valter.security.exposure import exposure_problem_of_config

    try:
        session = zenoh_config(config)
    except ValueError as exc:
        print(f"valter-gateway: {exc}", file=sys.stderr)
        return 2
    problem = exposure_problem_of_config(session)
    if problem and not args.insecure:
        print(f"valter-gateway: {problem}", file=sys.stderr)
        return 2
    if problem:
        logging.getLogger("gateway").warning("%s (started anyway: --insecure)", problem)
    if refusal_tap.wanted(session):  # Zenoh's own refusals into the summary
        refusal_tap.RefusalTap.install("valter-gateway: its listeners and its peers", session)
    try:
        gateway = Gateway(config, verifier)
    except OSError as exc:  # the recording or the timing log, checked above, failed now
        outputs = [f"{flag} {path}" for flag, path in _outputs(config) if path]
        where = exc.filename or " / ".join(outputs)
        print(f"valter-gateway: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    loop = _event_loop()
    try:
        code = loop.run_until_complete(gateway.run())
    except (RuntimeError, OSError) as exc:  # Zenoh session, recording file
        print(f"valter-gateway: {exc}", file=sys.stderr)
        code = 1
    finally:
        loop.close()
    if gateway.port.failure:  # a port refused for good (gateway.port): the reason, last
        print(f"valter-gateway: {gateway.port.failure}", file=sys.stderr)
    if args.json_summary:
        print(json.dumps(gateway.summary()), flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
