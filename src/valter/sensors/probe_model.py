"""The simulated probe's parameters (:class:`ProbeModel`) and its beam model.

The echo received at incidence angle theta (between the beam and the surface normal) is
``A(theta) = exp(-theta^2 / (2 w^2))`` (docs/sensing.md, P1; w the amplitude width in
degrees): the Gaussian approximation of the specular echo a flat transducer receives when
the reflected beam is turned by 2 theta. It is even in theta: the amplitude says nothing
about the direction of the tilt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from valter.sensors.ascan import AScanModel
from valter.sensors.parameters import FRACTION, NON_NEGATIVE, POSITIVE, check

MODELS = ("single", "tripod")
#: The tripod's element angles about the beam axis, degrees from TOOL u towards v.
TRIPOD_ANGLES_DEG = (90.0, 210.0, 330.0)


@dataclass(frozen=True)
class ProbeModel:
    """Probe parameters: the model (:data:`MODELS`), beam in TOOL (mm, unit vector), sound
    speed (m/s), the beam model's width (deg), noise and fault figures, the tripod's
    radius (mm) and whether to publish the A-scan. Angles in degrees, times in ms,
    probabilities in [0, 1]."""

    beam_origin_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    beam_direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    sound_speed_m_s: float = 1480.0
    max_range_mm: float = 500.0
    amplitude_width_deg: float = 6.0
    echo_threshold: float = 0.05
    noise_mm: float = 0.0
    noise_amplitude: float = 0.0
    latency_ms: float = 0.0
    latency_jitter_ms: float = 0.0
    dropout: float = 0.0
    model: str = "single"
    tripod_radius_mm: float = 10.0
    ascan: AScanModel | None = None

    def __post_init__(self) -> None:
        check(
            self, POSITIVE, "sound_speed_m_s", "max_range_mm", "amplitude_width_deg",
            "tripod_radius_mm",
        )  # fmt: skip
        check(self, NON_NEGATIVE, "noise_mm", "noise_amplitude", "latency_ms", "latency_jitter_ms")
        check(self, FRACTION, "echo_threshold", "dropout")
        if self.noise_mm > self.max_range_mm:  # a wider spread overflows the echo's time
            raise ValueError(
                f"noise_mm is {self.noise_mm!r}; allowed: at most max_range_mm "
                f"({self.max_range_mm:g})"
            )
        if not 100 <= self.sound_speed_m_s <= 1e4:
            raise ValueError(f"sound_speed_m_s is {self.sound_speed_m_s!r}; allowed: 100..10000")
        if self.model not in MODELS:
            raise ValueError(f"model is {self.model!r}; allowed: {', '.join(MODELS)}")
        d = np.asarray(self.beam_direction, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ValueError(
                f"beam_direction is {self.beam_direction!r}; allowed: a non-zero 3-vector"
            )

    def amplitude(self, incidence_deg: float) -> float:
        """The beam model (P1): the echo at ``incidence_deg`` relative to normal incidence."""
        return math.exp(-0.5 * (incidence_deg / self.amplitude_width_deg) ** 2)
