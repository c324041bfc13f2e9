"""``valter-sensor-ultrasound``: an immersion ultrasound probe simulated from the
emulator's ground truth and a TRUE workpiece that differs from the nominal one.

The probe publishes only what its hardware measures (docs/sensing.md). Two models:

- ``single`` (default, ``valter.sensor.ultrasound/2``): one transducer. The beam is a ray
  fixed in the TOOL frame (origin in mm, unit direction; default: from the tool point
  along the tool's +z, the VAL-II approach vector). It measures the round-trip time of
  flight ``t = 2 s / c`` of the front-surface echo (s the water path along the beam,
  c the configured sound speed; the standoff published is ``c t / 2``), the echo's peak
  amplitude and, with ``--ascan``, the gated waveform (:mod:`valter.sensors.ascan`: the
  front echo, flaw echoes, the back wall, noise). The amplitude falls with the incidence
  angle (the beam model of :mod:`valter.sensors.probe_model`) and says nothing about the
  direction of the tilt. The echo is lost below ``--echo-threshold``.
- ``tripod`` (``valter.sensor.ultrasound/1``): three parallel elements about the beam
  axis, each measuring its own range; the plane through their hit points gives the
  published incidence and tilt (:mod:`valter.sensors.probe_physics`).

Gaussian noise is added to each range (mm) and to the amplitude; dropouts lose the echo;
latency delays publication. The physics is :mod:`valter.sensors.probe_physics`, the
options :mod:`valter.sensors.probe_options`.
"""

from __future__ import annotations

import argparse
import sys
from typing import ClassVar

from valter.bus.payloads import Truth, UltrasoundEcho, UltrasoundSample
from valter.sensors.plugin import Reading, SensorPlugin
from valter.sensors.probe_model import ProbeModel
from valter.sensors.probe_options import (
    DEFAULT_WORKPIECE,
    add_probe_arguments,
    load_workpiece,
    probe_model_from_args,
)
from valter.sensors.probe_physics import UltrasoundSimulator

__all__ = [
    "DEFAULT_WORKPIECE",
    "ProbeModel",
    "UltrasoundProbe",
    "UltrasoundSimulator",
    "load_workpiece",
    "main",
]


class UltrasoundProbe(SensorPlugin):
    """The simulated immersion probe as a sensor plugin (``valter.sensors`` entry point)."""

    kind: ClassVar[str] = "ultrasound"
    sample_type = UltrasoundEcho
    description: ClassVar[str] = (
        "Simulated immersion ultrasound probe measuring a displaced workpiece at the "
        "emulator's ground-truth tool pose: time of flight, standoff, echo amplitude and the "
        "gated A-scan of a single transducer (default), or the surface tilt of a "
        "three-element tripod from its own element ranges."
    )
    default_rate_hz: ClassVar[float] = 1000.0

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        add_probe_arguments(parser)

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__(args)
        nominal = load_workpiece(args.workpiece)
        model = probe_model_from_args(args)
        if args.model == "tripod":
            self.sample_type = UltrasoundSample
        self.simulator = UltrasoundSimulator(
            nominal.displaced(args.offset, args.tilt), model, self.rng
        )
        build_ray_index = getattr(self.simulator.workpiece, "build_ray_index", None)
        if build_ray_index is not None:  # a mesh part: before the first sample, not in it
            build_ray_index()

    def measure(self, truth: Truth | None) -> Reading | None:
        assert truth is not None  # needs_truth: the runner only calls with ground truth
        return self.simulator.measure(truth.tool.matrix_mm())


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``valter-sensor-ultrasound``."""
    return UltrasoundProbe.main(argv)


if __name__ == "__main__":
    sys.exit(main())
