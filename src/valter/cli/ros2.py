"""``valter ros2``: ROS 2 nodes see and feed valter over Zenoh, in rmw_zenoh's form.

Publishes, in the namespace /<robot> (--namespace), joint_states
(sensor_msgs/msg/JointState, from the emulator's ground truth), tf (tf2_msgs/msg/TFMessage:
<robot>/base_link -> <robot>/tool -> <robot>/probe), tool_pose and commanded_pose
(geometry_msgs/msg/PoseStamped: the corrected tool, and the nominal one the program
commands, without the gateway's ALTER offset) and alter_cycle (valter_msgs/msg/AlterCycle,
the gateway's cycle state); subscribes to probe/range (sensor_msgs/msg/Range) and republishes
each as a valter ultrasound sample on valter/<robot>/sensor/ultrasound/<--sensor-id>, so a
ROS 2 node can feed the gateway (--sample-key signs the samples for a gateway started with
--keystore). A ROS 2 installation with rmw_zenoh_cpp and ROS_DOMAIN_ID=<--domain-id> sees
them with `ros2 topic list`. See protocols/ros2.md.

Prints one JSON line when ready (keys, topics, tokens), runs until SIGINT or SIGTERM and
then prints a JSON summary (messages published, ranges received, payloads rejected).

Exit codes: 0 stopped cleanly, 1 runtime problem (e.g. the Zenoh session could not open),
2 bad usage.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from valter.entry import stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    from valter.bus.config import add_zenoh_arguments

    p = subparsers.add_parser(
        "ros2",
        help="bridge valter to ROS 2 topics over Zenoh (rmw_zenoh's form, no ROS needed)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--robot", required=True, help="robot name, as in valter's keys")
    p.add_argument(
        "--domain-id", type=int, default=None,
        help="ROS domain id, 0..232 (default: $ROS_DOMAIN_ID, else 0)",
    )  # fmt: skip
    p.add_argument("--namespace", default="", help="ROS namespace (default /<robot>)")
    p.add_argument(
        "--frame-prefix", default="", help="prefix of TF frame ids (default <namespace>/)"
    )
    p.add_argument(
        "--sensor-id", default="ros2-range",
        help="id of the ultrasound sample key the Range is republished on (ros2-range)",
    )  # fmt: skip
    p.add_argument(
        "--sample-key", metavar="FILE",
        help="sign every republished sample with this sensor's HMAC key, so a gateway "
        "with --keystore takes it: the sample-keys.json of the folder "
        "sensor.ultrasound.<--sensor-id> from `valter keys init` (docs/security.md)",
    )  # fmt: skip
    p.add_argument(
        "--sound-speed", type=float, default=1480.0, metavar="M_S",
        help="sound speed for the samples' tof_us, m/s (1480, water)",
    )  # fmt: skip
    p.add_argument(
        "--probe-mm", default="0,0,0", metavar="X,Y,Z",
        help="probe frame origin in TOOL, mm (0,0,0: at the tool point)",
    )  # fmt: skip
    p.add_argument(
        "--beam-tool", default="-1,0,0", metavar="X,Y,Z",
        help="the probe beam's direction in TOOL, the probe frame's +z (-1,0,0, as the gateway)",
    )  # fmt: skip
    p.add_argument(
        "--workpiece", metavar="JSON",
        help="the registered work piece (as valter-sensor-ultrasound's): adds the frame "
        "<prefix>workpiece to tf (a cylinder's base centre, +z its axis)",
    )  # fmt: skip
    p.add_argument(
        "--insecure", action="store_true",
        help="start even when the Zenoh session is open to the network without "
        "authentication (a listener beyond loopback, multicast scouting: docs/security.md)",
    )  # fmt: skip
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def zenoh_session_config(args: argparse.Namespace):  # -> zenoh.Config, ValueError
    """The Zenoh session config of ``--zenoh-config``, ``--listen`` and ``--connect``;
    ValueError when the session would be open to the network without authentication (a
    listener beyond loopback, multicast or gossip scouting: the gateway's check,
    valter.security.exposure, docs/security.md) and ``--insecure`` was not given."""
    from valter.bus.config import session_config
    from valter.security.exposure import exposure_problem_of_config

    config = session_config(args.zenoh_config, args.listen, args.connect)
    problem = exposure_problem_of_config(config)
    if problem and not args.insecure:
        raise ValueError(problem)
    return config


def _config(args: argparse.Namespace):  # -> BridgeConfig, ValueError on bad usage
    from valter.bus.keys import check_chunk
    from valter.ros2.bridge import BridgeConfig
    from valter.ros2.names import check_ros_name, fully_qualified

    check_chunk("robot", args.robot)
    check_chunk("sensor id", args.sensor_id)
    domain = args.domain_id
    if domain is None:
        env = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
        if not env.isdigit():
            raise ValueError(f"ROS_DOMAIN_ID {env!r}; allowed: an integer 0..232")
        domain = int(env)
    if not 0 <= domain <= 232:
        raise ValueError(f"--domain-id {domain}; allowed: 0..232")
    if args.namespace:
        if not args.namespace.startswith("/"):
            raise ValueError(f"--namespace {args.namespace!r}; allowed: /name[/name...]")
        fully_qualified(args.namespace, "x")  # checks each token
    if not 100 <= args.sound_speed <= 10000:
        raise ValueError(f"--sound-speed {args.sound_speed}; allowed: 100..10000 m/s")
    try:
        probe = tuple(float(v) for v in args.probe_mm.split(","))
    except ValueError:
        probe = ()
    if len(probe) != 3 or not all(abs(v) <= 1000 for v in probe):
        raise ValueError(f"--probe-mm {args.probe_mm!r}; allowed: X,Y,Z in mm, each |v| <= 1000")
    beam = parse_direction("--beam-tool", args.beam_tool)
    workpiece = None
    if args.workpiece:
        from valter.cli.workpiece_option import workpiece_dict

        workpiece = workpiece_dict(args.workpiece)
    if args.frame_prefix:
        check_ros_name("--frame-prefix", args.frame_prefix.strip("/").replace("/", "_") or "x")
    return BridgeConfig(
        robot=args.robot, domain_id=domain, namespace=args.namespace,
        frame_prefix=args.frame_prefix, sensor_id=args.sensor_id,
        sound_speed_m_s=args.sound_speed, probe_mm=probe, beam_tool=beam,
        workpiece=workpiece,
    )  # fmt: skip


def parse_direction(flag: str, text: str) -> tuple[float, float, float]:
    """A unit direction from ``X,Y,Z`` text; ValueError naming ``flag`` otherwise."""
    import math

    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    norm = math.sqrt(sum(x * x for x in v)) if len(v) == 3 else 0.0
    if len(v) != 3 or not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"{flag} {text!r}; allowed: X,Y,Z of a non-zero direction")
    return (v[0] / norm, v[1] / norm, v[2] / norm)


def _signer(args: argparse.Namespace, robot: str, sensor_id: str):  # -> SampleSigner | None
    """The signer of ``--sample-key`` for the bridge's sample key; ValueError naming the
    file and what it holds otherwise."""
    if not args.sample_key:
        return None
    from valter.bus.keys import sensor_key
    from valter.security.verify import SampleSigner

    try:
        return SampleSigner.from_keystore(
            args.sample_key, sensor_key(robot, "ultrasound", sensor_id)
        )
    except ValueError as exc:  # KeystoreError is a ValueError
        raise ValueError(f"--sample-key: {exc}") from None


def run(args: argparse.Namespace) -> int:
    from valter.bus.session import open_session

    try:
        config = _config(args)
        signer = _signer(args, config.robot, config.sensor_id)
        zconfig = zenoh_session_config(args)
    except ValueError as exc:
        print(f"valter ros2: {exc}", file=sys.stderr)
        return 2
    from valter.ros2.bridge import Bridge

    stop = stop_on_signals()
    try:
        session = open_session(zconfig)
    except RuntimeError as exc:
        print(f"valter ros2: {exc}", file=sys.stderr)
        return 1
    try:
        bridge = Bridge(session, config, signer)
        try:
            ready = {
                "event": "ready",
                "namespace": config.ns(),
                "domain_id": config.domain_id,
                "topics": {name: t.key for name, t in bridge.topics.items()},
                "range_key": bridge.range_key,
                "sample_key": bridge.sample_key,
                "tokens": bridge.tokens(),
            }
            print(json.dumps(ready), flush=True)
            stop.wait()
        finally:
            bridge.close()
        print(json.dumps({"event": "summary", **bridge.summary()}), flush=True)
    finally:
        session.close()
    return 0
