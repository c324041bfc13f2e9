"""The simulated A-scan of a single-element immersion transducer, and its wire encoding.

Model (all amplitudes relative to the front-surface echo at normal incidence):

- the pulse is a Gaussian-windowed tone, ``p(t) = exp(-t^2 / (2 tau^2)) cos(2 pi f t)``
  (``f`` = 5 MHz, ``tau`` = 0.1 us by default: a broadband probe);
- the front-surface echo arrives at the time of flight ``t_f`` with the front amplitude
  ``A`` (the beam model of :mod:`valter.sensors.ultrasound`);
- inside the part sound travels at the material's speed ``c_m``; a flaw at depth ``d``
  echoes at ``t_f + 2 d / c_m`` with ``A k f_i``, the back wall at
  ``t_f + 2 L / c_m`` (``L`` the path to the far wall) with ``A k (1 - f)``, where ``f_i``
  is the share of the beam's spot (a Gaussian of standard deviation ``spot_mm`` on the
  surface) over flaw i, ``f`` the share over any flaw and ``k`` = 0.3 the interior echo
  ratio (transmission into the part and back, attenuation folded in);
- Gaussian noise of ``noise`` per sample; the gate opens 1 us before the front echo and
  closes 2 us after the back wall (at most :data:`ASCAN_MAX_SAMPLES` samples).

Refraction at oblique incidence is not modelled (the scan keeps the beam within a few
degrees of the normal).
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from valter.bus.payloads import ASCAN_MAX_SAMPLES, AScan
from valter.sensors.parameters import NON_NEGATIVE, POSITIVE, check
from valter.workpiece import Cylinder

if TYPE_CHECKING:
    from valter.planning.mesh_workpiece import MeshWorkpiece

INTERIOR_RATIO = 0.3
PRE_GATE_US = 1.0
POST_GATE_US = 2.0


@dataclass(frozen=True)
class AScanModel:
    """Transducer and digitiser: centre frequency (MHz), pulse width tau (us), sampling
    rate (MHz), spot standard deviation on the surface (mm), noise per sample."""

    frequency_mhz: float = 5.0
    pulse_us: float = 0.1
    sampling_mhz: float = 25.0
    spot_mm: float = 0.5
    noise: float = 0.01

    def __post_init__(self) -> None:
        check(self, POSITIVE, "frequency_mhz", "pulse_us", "sampling_mhz", "spot_mm")
        check(self, NON_NEGATIVE, "noise")


def spot_grid(spot_mm: float, n: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (n*n x 2, mm) across the beam's spot out to 2.5 standard deviations and
    their Gaussian weights (summing to 1)."""
    axis = np.linspace(-2.5, 2.5, n) * spot_mm
    u, v = np.meshgrid(axis, axis)
    offsets = np.column_stack([u.ravel(), v.ravel()])
    weights = np.exp(-0.5 * (offsets**2).sum(axis=1) / spot_mm**2)
    return offsets, weights / weights.sum()


class AScanSynthesizer:
    """Builds the gated A-scan of one measurement (see the module docstring)."""

    def __init__(self, model: AScanModel, rng: np.random.Generator) -> None:
        self.model, self.rng = model, rng
        self._offsets, self._weights = spot_grid(model.spot_mm)

    def echoes(
        self,
        part: Cylinder | MeshWorkpiece,
        hit_mm: np.ndarray,
        beam: np.ndarray,
        across: tuple[np.ndarray, np.ndarray],
    ) -> list[tuple[float, float]]:
        """(delay after the front echo in us, relative amplitude) of the flaw and
        back-wall echoes for the beam ``beam`` (WORLD unit vector) entering ``part`` at
        ``hit_mm``; ``across`` are two WORLD unit vectors spanning the spot. A flaw's
        share is that of the spot's rays meeting it (``part.flaw_cover``): a rod's flaw in
        its surface coordinates, a mesh part's disc by the ray's real path to it."""
        c_mm_us = part.sound_speed_m_s / 1000.0
        points = hit_mm + self._offsets[:, :1] * across[0] + self._offsets[:, 1:] * across[1]
        shadow = np.zeros(len(points), dtype=bool)
        out = []
        for mask, depth_mm in part.flaw_cover(points, hit_mm, beam):
            share = float(self._weights[mask].sum())
            if share > 1e-4:
                out.append((2.0 * depth_mm / c_mm_us, INTERIOR_RATIO * share))
            shadow |= mask
        wall = part.exit_distance(hit_mm, beam)
        share = 1.0 - float(self._weights[shadow].sum())
        out.append((2.0 * wall / c_mm_us, INTERIOR_RATIO * share))
        return out

    def waveform(self, tof_us: float, front: float, echoes: list[tuple[float, float]]) -> AScan:
        """The gated, digitised waveform: the front echo ``front`` at ``tof_us`` and
        ``echoes`` (delay after it in us, amplitude relative to ``front``)."""
        m = self.model
        period_us = 1.0 / m.sampling_mhz
        last = max((delay for delay, _ in echoes), default=0.0)
        start = max(0.0, tof_us - PRE_GATE_US)
        n = min(ASCAN_MAX_SAMPLES, int((tof_us + last + POST_GATE_US - start) / period_us) + 1)
        t = start + period_us * np.arange(n)
        signal = self._pulse(t - tof_us) * front
        for delay, amplitude in echoes:
            signal += self._pulse(t - tof_us - delay) * front * amplitude
        signal += m.noise * self.rng.standard_normal(n)
        counts = np.clip(np.rint(signal * 127.0), -127, 127).astype(np.int8)
        return AScan(start, 1000.0 * period_us, 1.0, base64.b64encode(counts.tobytes()).decode())

    def _pulse(self, t: np.ndarray) -> np.ndarray:
        m = self.model
        return np.exp(-0.5 * (t / m.pulse_us) ** 2) * np.cos(2.0 * math.pi * m.frequency_mhz * t)


def decode_ascan(ascan: AScan | dict) -> tuple[np.ndarray, np.ndarray]:
    """Times (us after the pulse) and values (relative to the normal-incidence front
    echo) of an A-scan, from the payload or its JSON mapping."""
    fields = ascan if isinstance(ascan, dict) else ascan.to_dict()
    counts = np.frombuffer(base64.b64decode(fields["data"]), dtype=np.int8)
    t = fields["start_us"] + fields["period_ns"] / 1000.0 * np.arange(len(counts))
    return t, counts.astype(float) * fields["scale"] / 127.0
