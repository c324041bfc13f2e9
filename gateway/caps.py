"""The caps on what the gateway sends, per component and per vector (wire counts).

KUKA RSI and the VAL-II controller limit each component of the correction; a
per-component cap of 10 mm still allows a 17.3 mm offset along a diagonal. The gateway
also caps the Euclidean norm of the translation and of the rotation, of the change per
cycle and of the offset (issue 11). :class:`Limits` are the caps of one ALTER session,
fixed at its start; :func:`clamp_to_caps` is used by
:meth:`gateway.correction.Corrector.step` on every reply; the caps are never exceeded,
whatever the inputs (tests/test_gateway_caps.py drives random wishes through it).

A part (translation or rotation) of a wish inside every cap, the common case, is
recognised by exact integer arithmetic (squared norms against squared caps) and sent as
is; only a part that breaks a cap takes the projection, so the reply path pays for the
geometry only where it clamps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from valter.protocol.messages import DEG, MM, STEP_MAX

if TYPE_CHECKING:
    from gateway.config import GatewayConfig
    from valter.protocol import AlterStart


@dataclass(frozen=True, slots=True)
class Limits:
    """Per-component caps in wire counts: change per cycle and total offset."""

    step: tuple[int, ...]
    total: tuple[int, ...]

    @classmethod
    def effective(cls, config: GatewayConfig, start: AlterStart) -> Limits:
        """The smaller of the configured caps, the controller's limits and the wire range
        (a non-cumulative reply carries the whole offset in a 12-bit count)."""
        step_mm = min(config.step_cap_mm, start.step_limit_mm)
        step_deg = min(config.step_cap_deg, start.step_limit_deg)
        total_mm = min(config.total_cap_mm, start.total_limit_mm)
        total_deg = min(config.total_cap_deg, start.total_limit_deg)
        step = (round(step_mm * MM),) * 3 + (round(step_deg * DEG),) * 3
        total = [round(total_mm * MM)] * 3 + [round(total_deg * DEG)] * 3
        if not start.cumulative:
            total = [min(t, STEP_MAX) for t in total]
        return cls(tuple(min(s, STEP_MAX) for s in step), tuple(total))


def clamp_to_caps(
    previous: list[int], wanted: list[int], step: tuple[int, ...], cap: tuple[int, ...]
) -> tuple[list[int], bool, bool]:
    """The offset to send (wire counts, mode axes: dx dy dz in 0.01 mm, rx ry rz in
    0.001 deg) when ``wanted`` follows ``previous``, within the caps per component and
    per vector: the change of offset within ``step`` and the offset within ``cap``, each
    component, and the translation and rotation parts of each as vectors (Euclidean norm
    within the first component's cap of that part: per-component caps alone let a
    10 mm cap become a 17 mm offset). The vector caps project onto the ball (the nearest
    point, truncated toward zero); if rounding would break a cap, that part holds
    ``previous``. Returns the offset and whether the step and the total were clamped."""
    low, s_low, t_low = _part(previous[:3], wanted[:3], step[:3], cap[:3])
    high, s_high, t_high = _part(previous[3:], wanted[3:], step[3:], cap[3:])
    return low + high, s_low or s_high, t_low or t_high


def _part(
    before: list[int], wanted: list[int], step: tuple[int, ...], cap: tuple[int, ...]
) -> tuple[list[int], bool, bool]:
    """One part (translation or rotation, three counts): ``wanted`` as is when it breaks
    no cap of the part, per component or as a vector (integer tests: for integers
    ``sqrt(n) > s`` is ``n > s * s``), else :func:`_project`."""
    b0, b1, b2 = before
    w0, w1, w2 = wanted
    d0, d1, d2 = w0 - b0, w1 - b1, w2 - b2
    s0, s1, s2 = step
    c0, c1, c2 = cap
    if (
        -s0 <= d0 <= s0 and -s1 <= d1 <= s1 and -s2 <= d2 <= s2
        and -c0 <= w0 <= c0 and -c1 <= w1 <= c1 and -c2 <= w2 <= c2
        and d0 * d0 + d1 * d1 + d2 * d2 <= s0 * s0
        and w0 * w0 + w1 * w1 + w2 * w2 <= c0 * c0
    ):  # fmt: skip
        return [w0, w1, w2], False, False
    return _project(before, wanted, step, cap)


def _project(
    before: list[int], wanted: list[int], step: tuple[int, ...], cap: tuple[int, ...]
) -> tuple[list[int], bool, bool]:
    """One part (translation or rotation, three counts) of :func:`clamp_to_caps`: each
    component's change to ``+-step`` and offset to ``+-cap``, then the change's norm to
    ``step[0]`` and the offset's to ``cap[0]`` (scaled, truncated toward zero), else
    ``before``. The vector tests are on integers (``sqrt(n) > s`` is ``n > s * s``)."""
    b0, b1, b2 = before
    s0, s1, s2 = step
    c0, c1, c2 = cap
    x0, x1, x2 = wanted[0] - b0, wanted[1] - b1, wanted[2] - b2
    d0, d1, d2 = _clip(x0, s0), _clip(x1, s1), _clip(x2, s2)
    clamped_step = d0 != x0 or d1 != x1 or d2 != x2
    y0, y1, y2 = b0 + d0, b1 + d1, b2 + d2
    a0, a1, a2 = _clip(y0, c0), _clip(y1, c1), _clip(y2, c2)
    clamped_total = a0 != y0 or a1 != y1 or a2 != y2
    d0, d1, d2 = a0 - b0, a1 - b1, a2 - b2
    n = d0 * d0 + d1 * d1 + d2 * d2
    if n > s0 * s0:
        clamped_step = True
        f = s0 / math.sqrt(n)
        a0, a1, a2 = b0 + int(d0 * f), b1 + int(d1 * f), b2 + int(d2 * f)
    n = a0 * a0 + a1 * a1 + a2 * a2
    if n > c0 * c0:
        clamped_total = True
        f = c0 / math.sqrt(n)
        a0, a1, a2 = int(a0 * f), int(a1 * f), int(a2 * f)
    d0, d1, d2 = a0 - b0, a1 - b1, a2 - b2
    if not (
        d0 * d0 + d1 * d1 + d2 * d2 <= s0 * s0
        and a0 * a0 + a1 * a1 + a2 * a2 <= c0 * c0
        and -s0 <= d0 <= s0 and -s1 <= d1 <= s1 and -s2 <= d2 <= s2
        and -c0 <= a0 <= c0 and -c1 <= a1 <= c1 and -c2 <= a2 <= c2
    ):  # fmt: skip
        return [b0, b1, b2], clamped_step, clamped_total
    return [a0, a1, a2], clamped_step, clamped_total


def _clip(x: int, limit: int) -> int:
    """``x`` within ``+-limit`` (``limit`` >= 0): ``min(max(x, -limit), limit)`` without
    the two builtin calls."""
    if x > limit:
        return limit
    return -limit if x < -limit else x
