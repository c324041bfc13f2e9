"""The cell in Foxglove's well-known schemas from what the gateway knows at each cycle,
for the gateway's own recording (gateway/recorder.py), so that the recording opens with
the shipped layout (docs/foxglove/valter-layout.json) without a conversion.

From the controller and the sensor only, never the emulator's truth: the flange from the
joints the reply was computed at (closed-form PUMA 560 kinematics), the tool in the
flange from the first LOCATION_REPORT (:func:`valter.foxglove.convert.tool_in_flange`),
the probe frame's +z along the configured ``beam_tool``, the beam as long as the
standoff of the sample the cycle used (a stub while holding). Channels: ``/plot/standoff``
and ``/plot/latency`` (JSON, :mod:`.channels`) one message per cycle; ``/tf``
(foxglove.FrameTransforms) and ``/scene`` (foxglove.SceneUpdate: the arm, the beam) one per
cycle up to :data:`SCENE_RATE_HZ`, every n-th cycle above it (the first of each n, counted
from each session's first cycle): a 3D
panel gains nothing from 250 updates a second, and at 4 ms cycles their encoding was a
third of the gateway's bookkeeping. The gateway's own channels keep every cycle.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove import messages as fm

from valter.foxglove import scene
from valter.foxglove.channels import (
    LATENCY,
    LATENCY_SCHEMA,
    SCENE,
    STANDOFF,
    STANDOFF_SCHEMA,
    TF,
    LatencyHistogram,
    standoff_message,
)
from valter.foxglove.convert import tool_in_flange
from valter.kinematics.dh import link_frames
from valter.paths import BEAM_TOOL
from valter.protocol.timing import cycle_stride
from valter.ros2.messages import probe_in_tool

#: the most ``/tf`` and ``/scene`` messages a second (cycles up to 50 Hz: all of them)
SCENE_RATE_HZ = 50.0


@dataclass(frozen=True)
class ChannelSpec:
    """One channel as MCAP registers it: topic, schema (name, encoding, bytes) and the
    messages' encoding."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str


def _protobuf(topic: str, message_type: Any) -> ChannelSpec:
    schema = message_type.get_schema()
    return ChannelSpec(topic, schema.name, schema.encoding, bytes(schema.data), "protobuf")


def _json(topic: str, schema: dict[str, Any]) -> ChannelSpec:
    return ChannelSpec(topic, schema["title"], "jsonschema", json.dumps(schema).encode(), "json")


CHANNELS = (
    _protobuf(TF, fm.FrameTransforms),
    _protobuf(SCENE, fm.SceneUpdate),
    _json(STANDOFF, STANDOFF_SCHEMA),
    _json(LATENCY, LATENCY_SCHEMA),
)


class RecordedCell:
    """Turns each answered cycle into the encoded messages of :data:`CHANNELS`.

    ``config`` is the gateway's configuration (``beam_tool``: the beam in TOOL;
    ``standoff_mm``: the desired standoff, mm)."""

    def __init__(self, config: dict[str, Any]) -> None:
        self._probe = probe_in_tool((0.0, 0.0, 0.0), tuple(config.get("beam_tool", BEAM_TOOL)))
        self._desired_mm = config.get("standoff_mm")
        self._tool: np.ndarray | None = None
        self._histogram = LatencyHistogram()
        self._cycles = 0

    def new_session(self) -> None:
        """ALTER started: its first cycle gets ``/tf`` and ``/scene``."""
        self._cycles = 0

    def take_location(self, fields: dict[str, Any]) -> None:
        """A LOCATION_REPORT's fields (mm, degrees): the first gives the tool in the flange."""
        if self._tool is None:
            self._tool = tool_in_flange(fields)

    def cycle(
        self,
        t_ns: int,
        joints_deg: Sequence[float],
        standoff_mm: float | None,
        latency_ms: float,
        margin_ms: float,
        period_us: int,
    ) -> list[tuple[str, bytes]]:
        """(topic, encoded message) of one cycle at wall time ``t_ns``: the joints (deg)
        the reply was computed at, the standoff of the sample used (None while holding),
        the cycle's period (µs, ALTER_START): ``/tf`` and ``/scene`` only on every
        :func:`valter.protocol.timing.cycle_stride`-th cycle (5th at 4 ms)."""
        echo = standoff_mm is not None
        error = error_of(standoff_mm, self._desired_mm)
        plots = [
            (STANDOFF, standoff_message(standoff_mm, error, echo).encode()),
            (LATENCY, self._histogram.message(latency_ms, margin_ms).encode()),
        ]
        self._cycles += 1
        if (self._cycles - 1) % cycle_stride(period_us / 1e6, SCENE_RATE_HZ):
            return plots
        frames = link_frames(np.radians(np.asarray(joints_deg, dtype=float)))
        flange = frames[-1]  # the DH frames 0..6: the last is the flange
        points = np.array([f[:3, 3] for f in frames])
        tool = self._tool if self._tool is not None else np.eye(4)
        arm = scene.arm_entity(t_ns, list(joints_deg), points)
        beam = scene.beam_entity(t_ns, standoff_mm, echo)
        return [
            (TF, scene.frame_transforms(t_ns, flange, tool, self._probe).encode()),
            (SCENE, scene.scene_update([arm, beam]).encode()),
            *plots,
        ]


def error_of(standoff_mm: float | None, desired_mm: float | None) -> float | None:
    """Measured minus desired standoff (mm), when both are known."""
    return None if standoff_mm is None or desired_mm is None else standoff_mm - float(desired_mm)
