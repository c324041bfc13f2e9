"""The probe physics without any I/O (:class:`UltrasoundSimulator`): a tool pose and the
TRUE workpiece in, the fields a real probe would publish out (docs/sensing.md 1.1-1.2).

- ``single``: the range s along the beam to the surface (plus noise), the time of flight
  ``t = 2 s / c``, the standoff ``c t / 2``, the amplitude of the beam model (P1) and,
  optionally, the A-scan (:mod:`valter.sensors.ascan`). No tilt, no incidence.
- ``tripod``: three parallel elements, each with its own range; the plane through their
  hit points gives the tilt (rotations about TOOL u and v turning the beam onto that
  plane's inward normal), the incidence and the standoff where the beam axis meets it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from valter.sensors.ascan import AScanSynthesizer
from valter.sensors.plugin import Reading
from valter.sensors.probe_model import TRIPOD_ANGLES_DEG, ProbeModel
from valter.workpiece import Hit, Workpiece


class UltrasoundSimulator:
    """The probe physics: :meth:`measure` maps a tool pose to a sample's measurement
    fields. Deterministic for a given ``rng`` state and sequence of poses: every call draws
    the same count of random numbers from ``rng`` whatever the outcome (the A-scan's noise
    comes from a generator seeded from ``rng`` once, at construction)."""

    def __init__(self, workpiece: Workpiece, model: ProbeModel, rng: np.random.Generator) -> None:
        self.workpiece, self.model, self.rng = workpiece, model, rng
        d = np.asarray(model.beam_direction, dtype=float)
        self._d = d / np.linalg.norm(d)
        x = np.array([1.0, 0.0, 0.0]) if abs(self._d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = x - (x @ self._d) * self._d
        self._u = u / np.linalg.norm(u)
        self._v = np.cross(self._d, self._u)
        self._o = np.asarray(model.beam_origin_mm, dtype=float)
        angles = np.radians(TRIPOD_ANGLES_DEG)
        self._elements = [
            self._o + model.tripod_radius_mm * (math.cos(a) * self._u + math.sin(a) * self._v)
            for a in angles
        ]
        self._ascan = None
        if model.ascan is not None:
            seed = int(rng.integers(2**63))
            self._ascan = AScanSynthesizer(model.ascan, np.random.default_rng(seed))

    def measure(self, tool_world_mm: np.ndarray) -> Reading:
        """One measurement with the tool at ``tool_world_mm`` (4x4 WORLD <- TOOL, mm)."""
        m = self.model
        noise = self.rng.standard_normal(4)
        drop, jitter = self.rng.random(), self.rng.standard_normal()
        delay_s = max(0.0, m.latency_ms + m.latency_jitter_ms * jitter) / 1000.0
        if drop < m.dropout:
            return Reading(self._lost(0.0), delay_s)
        if m.model == "tripod":
            return Reading(self._tripod(tool_world_mm, noise), delay_s)
        rotation, position = tool_world_mm[:3, :3], tool_world_mm[:3, 3]
        beam = rotation @ self._d
        echo = self._echo(rotation @ self._o + position, beam)
        if echo is None:
            return Reading(self._lost(0.0), delay_s)
        hit, amplitude = echo
        amplitude = min(1.0, max(0.0, amplitude + m.noise_amplitude * noise[3]))
        if amplitude < m.echo_threshold:
            return Reading(self._lost(amplitude), delay_s)
        standoff = max(0.0, hit.distance_mm + m.noise_mm * noise[0])
        tof_us = 2e3 * standoff / m.sound_speed_m_s
        ascan = None
        if self._ascan is not None:
            echoes = []
            if hasattr(self.workpiece, "flaw_cover"):  # a rod or a mesh part: a solid
                across = (rotation @ self._u, rotation @ self._v)
                echoes = self._ascan.echoes(self.workpiece, hit.point_mm, beam, across)
            ascan = self._ascan.waveform(tof_us, amplitude, echoes)
        fields = {
            "echo": True,
            "standoff_mm": standoff,
            "tof_us": tof_us,
            "amplitude": amplitude,
            "sound_speed_m_s": m.sound_speed_m_s,
            "ascan": ascan,
        }
        return Reading(fields, delay_s)

    def _echo(self, origin: np.ndarray, beam: np.ndarray) -> tuple[Hit, float] | None:
        """The TRUE surface's hit along one element's ray (WORLD) and its noiseless echo
        amplitude (P1), or None: no surface within range, or the surface seen from inside."""
        hit = self.workpiece.intersect(origin, beam)
        if hit is None or hit.distance_mm > self.model.max_range_mm:
            return None
        cos_incidence = -float(beam @ hit.normal)
        if cos_incidence <= 0.0:
            return None
        return hit, self.model.amplitude(math.degrees(math.acos(min(1.0, cos_incidence))))

    def _tripod(self, tool_world_mm: np.ndarray, noise: np.ndarray) -> dict[str, Any]:
        """The tripod's fields: each element's range to the TRUE surface (plus noise),
        and the plane through the three hit points, in TOOL."""
        m = self.model
        rotation, position = tool_world_mm[:3, :3], tool_world_mm[:3, 3]
        beam = rotation @ self._d
        points, amplitudes = [], []
        for i, origin in enumerate(self._elements):
            echo = self._echo(rotation @ origin + position, beam)
            if echo is None:
                return self._lost(0.0)
            amplitudes.append(echo[1])
            points.append(origin + (echo[0].distance_mm + m.noise_mm * noise[i]) * self._d)
        amplitude = min(1.0, max(0.0, float(np.mean(amplitudes)) + m.noise_amplitude * noise[3]))
        if amplitude < m.echo_threshold:
            return self._lost(amplitude)
        normal = np.cross(points[1] - points[0], points[2] - points[0])
        normal /= np.linalg.norm(normal)
        inward = normal if normal @ self._d > 0 else -normal
        md, mu, mv = float(inward @ self._d), float(inward @ self._u), float(inward @ self._v)
        standoff = max(0.0, float((points[0] - self._o) @ inward) / md)
        tilt = (math.degrees(math.atan2(-mv, md)), math.degrees(math.atan2(mu, md)))
        return {
            "echo": True,
            "standoff_mm": standoff,
            "tof_us": 2e3 * standoff / m.sound_speed_m_s,
            "amplitude": amplitude,
            "tilt_deg": tuple(max(-90.0, min(90.0, t)) for t in tilt),
            "incidence_deg": math.degrees(math.acos(min(1.0, md))),
            "sound_speed_m_s": m.sound_speed_m_s,
        }

    def _lost(self, amplitude: float) -> dict[str, Any]:
        fields: dict[str, Any] = {
            "echo": False,
            "standoff_mm": None,
            "tof_us": None,
            "amplitude": amplitude,
            "sound_speed_m_s": self.model.sound_speed_m_s,
        }
        if self.model.model == "tripod":
            fields.update(tilt_deg=None, incidence_deg=None)
        else:
            fields["ascan"] = None
        return fields
