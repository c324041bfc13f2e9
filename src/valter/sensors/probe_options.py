"""The command-line options of ``valter-sensor-ultrasound``: the workpiece (nominal model,
true displacement) and the probe (:class:`~valter.sensors.probe_model.ProbeModel`).

Each numeric probe option is one row of :data:`NUMBER_OPTIONS` (flag, the ProbeModel field
it sets, its metavar and help), each A-scan option one of :data:`ASCAN_OPTIONS` (the
AScanModel field), so its default is always the model's.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from valter.argv import parse_text, read_text_file
from valter.sensors.ascan import AScanModel
from valter.sensors.probe_model import MODELS, ProbeModel
from valter.workpiece import Workpiece, workpiece_from_dict

#: The nominal workpiece when none is given: an upright rod 80 mm across, 500 mm tall,
#: standing on a table 300 mm above the floor, 500 mm in front of the robot.
DEFAULT_WORKPIECE: dict[str, Any] = {
    "type": "cylinder",
    "base_mm": [500.0, 0.0, 300.0],
    "axis": [0.0, 0.0, 1.0],
    "radius_mm": 40.0,
    "height_mm": 500.0,
}

#: (flag, ProbeModel field, metavar, help): the probe's numeric options.
NUMBER_OPTIONS: tuple[tuple[str, str, str, str], ...] = (
    ("--sound-speed", "sound_speed_m_s", "M_S", "speed of sound in water, m/s"),
    ("--max-range", "max_range_mm", "MM", "longest water path that still gives an echo, mm"),
    ("--amplitude-width-deg", "amplitude_width_deg", "DEG",
     "incidence angle where the echo falls to exp(-1/2)"),
    ("--echo-threshold", "echo_threshold", "A", "weakest detectable echo, 0..1"),
    ("--noise-mm", "noise_mm", "MM", "standard deviation of each measured range, mm"),
    ("--noise-amplitude", "noise_amplitude", "A", "standard deviation of the amplitude"),
    ("--latency-ms", "latency_ms", "MS", "delay from measurement to publication, ms"),
    ("--latency-jitter-ms", "latency_jitter_ms", "MS", "standard deviation of that delay, ms"),
    ("--tripod-radius", "tripod_radius_mm", "MM",
     "tripod: distance of each element from the beam axis, mm"),
    ("--dropout", "dropout", "P", "probability that an echo is lost, 0..1"),
)  # fmt: skip
#: (flag, AScanModel field, metavar, help): the A-scan's numeric options.
ASCAN_OPTIONS: tuple[tuple[str, str, str, str], ...] = (
    ("--ascan-noise", "noise", "A", "noise per A-scan sample, relative to the front echo"),
    ("--spot", "spot_mm", "MM", "standard deviation of the beam's spot on the surface, mm"),
)


def _numbers(count: int, example: str):
    words = {2: "two", 3: "three"}

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(p) for p in text.split(","))
        except ValueError:
            values = ()
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"{text!r}; allowed: {words[count]} numbers {example}")
        return values

    return parse


def load_workpiece(text: str | None) -> Workpiece:
    """The workpiece of ``--workpiece``: inline JSON, ``@FILE`` with JSON, or None for
    :data:`DEFAULT_WORKPIECE`; a ``{"type": "mesh"}`` is a
    :class:`valter.planning.mesh_workpiece.MeshWorkpiece`. A FILE is read bounded
    (:func:`valter.argv.read_text_file`: at most 1 MiB of UTF-8)."""
    if text is None:
        return workpiece_from_dict(DEFAULT_WORKPIECE)
    source = "--workpiece"
    if text.startswith("@"):
        source = text[1:]
        try:
            text = read_text_file(source)
        except ValueError as exc:
            raise ValueError(f"workpiece file {exc}") from None
    data = parse_text(text, source, json.loads, "JSON")
    if isinstance(data, dict) and data.get("type") == "mesh":  # a CAD part (docs/planning.md)
        from valter.planning.mesh_workpiece import MeshWorkpiece, ModelError

        try:
            return MeshWorkpiece.from_dict(data)
        except ModelError as exc:
            raise ValueError(f"{source}: {exc}") from None
    return workpiece_from_dict(data)


#: Why the probe's defaults alone do not feed a planned scan, and what does (docs/sensing.md 1.0).
COMPOSE_NOTE = (
    "The defaults (beam +z in TOOL, the rod above) are not the planner's or the gateway's: "
    "a scan from `valter paths` or `valter plan cylinder` points the beam along TOOL -x "
    "(its beam_tool, the gateway's --beam-tool default) at a rod based at 500,150,200, "
    "radius 40, height 200, so with the defaults the beam finds no surface (no_echo). Give "
    "--beam-dir -1,0,0 (it must equal the plan's beam_tool and the gateway's --beam-tool; a mesh "
    'plan names its own) and --workpiece the planned part, e.g. \'{"type": "cylinder", '
    '"base_mm": [500, 150, 200], "axis": [0, 0, 1], "radius_mm": 40, '
    "\"height_mm\": 200}', with --offset/--tilt for the true part's error."
)


def add_probe_arguments(parser: argparse.ArgumentParser) -> None:
    """The workpiece, probe and A-scan option groups, and :data:`COMPOSE_NOTE` at the top
    of the epilog."""
    parser.epilog = COMPOSE_NOTE + (f" {parser.epilog}" if parser.epilog else "")
    g = parser.add_argument_group("workpiece (WORLD frame, mm and degrees)")
    g.add_argument(
        "--workpiece",
        metavar="JSON|@FILE",
        help="NOMINAL workpiece as JSON (see valter.workpiece), default: "
        + json.dumps(DEFAULT_WORKPIECE),
    )
    g.add_argument(
        "--offset",
        type=_numbers(3, "X,Y,Z"),
        default=(0.0, 0.0, 0.0),
        metavar="X,Y,Z",
        help="true minus nominal position, mm (default: 0,0,0)",
    )
    g.add_argument(
        "--tilt",
        type=_numbers(2, "AX,AY"),
        default=(0.0, 0.0),
        metavar="AX,AY",
        help="true tilt about WORLD X then WORLD Y, degrees, about the base centre "
        "(cylinder) or reference point (plane) (default: 0,0)",
    )
    p = parser.add_argument_group("probe")
    defaults = ProbeModel()
    for flag, what, help_ in (
        ("--beam-origin", "beam_origin_mm", "beam origin in TOOL, mm"),
        ("--beam-dir", "beam_direction", "beam direction in TOOL"),
    ):
        default = getattr(defaults, what)
        shown = ",".join(f"{v:g}" for v in default)
        p.add_argument(
            flag,
            dest=what,
            type=_numbers(3, "X,Y,Z"),
            default=default,
            metavar="X,Y,Z",
            help=f"{help_} (default: {shown})",
        )
    _add_numbers(p, NUMBER_OPTIONS, defaults)
    p.add_argument(
        "--model",
        choices=MODELS,
        default=defaults.model,
        help="single: one transducer, publishes valter.sensor.ultrasound/2 (time of "
        "flight, standoff, amplitude, optional A-scan); tripod: three elements whose "
        "ranges give the surface tilt, publishes valter.sensor.ultrasound/1 "
        "(default: single)",
    )
    a = parser.add_argument_group("A-scan (single model; valter.sensors.ascan)")
    a.add_argument("--ascan", action="store_true", help="publish the gated A-scan with each echo")
    _add_numbers(a, ASCAN_OPTIONS, AScanModel())


def _add_numbers(group: argparse._ArgumentGroup, rows, defaults: object) -> None:
    """One float option per row (flag, field, metavar, help) whose dest is the field and
    whose default is that field of ``defaults`` (a model with its default values)."""
    for flag, what, metavar, help_ in rows:
        default = getattr(defaults, what)
        group.add_argument(
            flag, dest=what, type=float, default=default, metavar=metavar,
            help=f"{help_} (default: {default:g})",
        )  # fmt: skip


def probe_model_from_args(args: argparse.Namespace) -> ProbeModel:
    """The :class:`ProbeModel` of the parsed options (ValueError names a bad value)."""
    fields = {what: getattr(args, what) for _, what, _, _ in NUMBER_OPTIONS}
    scan = {what: getattr(args, what) for _, what, _, _ in ASCAN_OPTIONS}
    return ProbeModel(
        beam_origin_mm=args.beam_origin_mm,
        beam_direction=args.beam_direction,
        model=args.model,
        ascan=AScanModel(**scan) if args.ascan else None,
        **fields,
    )
