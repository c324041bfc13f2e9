"""``valter view``: watch the cell in Foxglove, live or from a recording.

Live (--live): subscribes to the robot's ground truth, sensor samples and gateway cycles
on Zenoh and serves them over Foxglove's WebSocket protocol (foxglove-sdk) on
ws://HOST:PORT: /tf (foxglove.FrameTransforms base_link -> flange -> tool -> probe), /scene
(foxglove.SceneUpdate: the work piece, the probe beam), /plot/standoff, /plot/latency
(with the latency histogram) and /gateway/cycle. Open Foxglove, "Open connection",
Foxglove WebSocket, ws://127.0.0.1:8765, and load docs/foxglove/valter-layout.json.
Prints one JSON line when serving (url, port, topics), runs until SIGINT or SIGTERM.

Recording (RUN.mcap --out FILE): writes a copy of a gateway recording with the same
channels added, built from what the recording holds (reported joints, accepted samples,
cycles), for Foxglove with the shipped layout. Prints the new channels' message counts.

--workpiece takes the JSON of the work piece (as valter-sensor-ultrasound's) to draw it.

Exit codes: 0 done (a conversion: also when stdout has gone once --out is written) or
stopped cleanly, 1 runtime problem (unreadable recording, port in use, Zenoh session), 2 bad
usage.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from valter.argv import check_output_file
from valter.entry import report_of_done_work, stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    from valter.bus.config import add_zenoh_arguments

    p = subparsers.add_parser(
        "view",
        help="serve the cell live to Foxglove, or add Foxglove channels to a recording",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("recording", nargs="?", type=Path, help="gateway recording (RUN.mcap)")
    p.add_argument("--out", type=Path, help="the Foxglove recording to write (not existing)")
    p.add_argument("--live", action="store_true", help="serve live from Zenoh")
    p.add_argument("--robot", default="demo", help="robot name in the keys (live; demo)")
    p.add_argument(
        "--host", default="127.0.0.1",
        help="WebSocket host (127.0.0.1); another needs --insecure: the server has no "
        "authentication",
    )  # fmt: skip
    p.add_argument(
        "--insecure", action="store_true",
        help="allow --host beyond loopback (anyone who reaches the port sees the cell), and "
        "a Zenoh session open to the network without authentication (docs/security.md)",
    )  # fmt: skip
    p.add_argument("--port", type=int, default=8765, help="WebSocket port (8765; 0: any)")
    p.add_argument("--workpiece", help='work piece JSON, e.g. {"type": "cylinder", ...}')
    p.add_argument(
        "--standoff-mm", type=float, default=None,
        help="desired standoff for /plot/standoff's error (live; the recording has its own)",
    )  # fmt: skip
    p.add_argument(
        "--beam-tool", default="-1,0,0", metavar="X,Y,Z",
        help="beam direction in TOOL (live; -1,0,0 as the gateway; a recording has its own)",
    )  # fmt: skip
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def _loopback(host: str) -> bool:
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _workpiece(text: str | None) -> dict | None:
    if text is None:
        return None
    from valter.cli.workpiece_option import workpiece_dict

    return workpiece_dict(text)


def run(args: argparse.Namespace) -> int:
    try:
        if args.live == (args.recording is not None):
            raise ValueError("give either RUN.mcap --out FILE or --live")
        if args.recording is not None and args.out is None:
            raise ValueError("RUN.mcap needs --out FILE")
        if args.out is not None and args.out.exists():
            raise ValueError(f"--out {args.out} exists; allowed: a new file")
        if args.out is not None:
            check_output_file(args.out, "--out")  # its folder exists and may be written
        if args.live and not _loopback(args.host) and not args.insecure:
            raise ValueError(
                f"--host {args.host} is beyond loopback and the server has no "
                "authentication; allowed: 127.0.0.1, ::1, localhost, or add --insecure"
            )
        if not 0 <= args.port <= 65535:
            raise ValueError(f"--port {args.port}; allowed: 0..65535")
        workpiece = _workpiece(args.workpiece)
        from valter.cli.ros2 import parse_direction

        args.beam = parse_direction("--beam-tool", args.beam_tool)
    except ValueError as exc:
        print(f"valter view: {exc}", file=sys.stderr)
        return 2
    if args.recording is not None:
        return _convert(args, workpiece)
    return _live(args, workpiece)


def _convert(args: argparse.Namespace, workpiece: dict | None) -> int:
    from valter.foxglove.convert import convert

    if not args.recording.is_file():
        print(f"valter view: {args.recording}: no such file", file=sys.stderr)
        return 1
    try:
        counts = convert(args.recording, args.out, workpiece=workpiece)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        reason = str(exc)
        if isinstance(exc, (KeyError, TypeError)):  # a field missing or of the wrong type
            reason = f"not a valter-gateway recording (a message lacks or mistypes {exc})"
        args.out.unlink(missing_ok=True)  # ours: --out did not exist (checked above)
        print(f"valter view: {args.recording}: {reason}", file=sys.stderr)
        return 1
    with report_of_done_work("valter view"):
        print(json.dumps({"out": str(args.out), "messages": counts}))
    return 0


def _live(args: argparse.Namespace, workpiece: dict | None) -> int:
    import foxglove

    from valter.bus.keys import check_chunk
    from valter.bus.session import open_session
    from valter.cli.ros2 import zenoh_session_config
    from valter.foxglove.channels import CellChannels
    from valter.foxglove.live import LiveCell

    try:
        check_chunk("robot", args.robot)
        zconfig = zenoh_session_config(args)
    except ValueError as exc:
        print(f"valter view: {exc}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    ctx = foxglove.Context()
    channels = CellChannels(ctx)
    try:
        server = foxglove.start_server(
            name=f"valter {args.robot}", host=args.host, port=args.port, context=ctx
        )
    except Exception as exc:  # foxglove raises its own error for a port in use
        print(f"valter view: cannot serve on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 1
    try:
        session = open_session(zconfig)
    except RuntimeError as exc:
        server.stop()
        print(f"valter view: {exc}", file=sys.stderr)
        return 1
    cell = LiveCell(session, channels, args.robot, workpiece=workpiece,
                    standoff_mm=args.standoff_mm, beam_tool=args.beam)  # fmt: skip
    try:
        url = f"ws://{args.host}:{server.port}"
        print(json.dumps({"event": "serving", "url": url, "port": server.port,
                          "topics": channels.topics()}), flush=True)  # fmt: skip
        stop.wait()
    finally:
        cell.close()
        session.close()
        server.stop()
    print(json.dumps({"event": "summary", **cell.counts}), flush=True)
    return 0
