"""The PUMA 560's free probe roll: the null-space term of the paper's eq. (6).

With the axisymmetric probe the task is 5-D (tool-point position and beam direction,
:class:`valter.generator.AxisTask`), so one joint-space direction leaves the probe's beam
where it is and only rolls the probe about it. The secondary term
``K alpha (I - J+ J) grad Phi`` moves along that direction to raise ``Phi``:

- ``singularity``: Phi = the smallest singular value of the 6x6 Jacobian (m/rad), the
  distance to the nearest singularity, for this wrist-down scan the wrist singularity
  (joint 5 near 0);
- ``joint_limits``: Phi = the log-distance to the joint limits
  (:class:`valter.generator.JointLimitDistance`).

alpha follows eq. (9) for a prescribed rate dPhi/dt = +1 per s, clipped to the roll
speed; :func:`roll_scale` keeps the total roll within the configured limit so the
ALTER offset's rotation stays inside the caps.
"""

from __future__ import annotations

import math

from valter.generator import (
    JointLimitDistance,
    MinSingularValue,
    PrescribedRate,
    Secondary,
)

OBJECTIVES = ("singularity", "joint_limits")


def puma_secondary(objective: str, roll_speed_deg_s: float, kin) -> Secondary:
    """The secondary term for ``objective`` (one of :data:`OBJECTIVES`) whose joint speed
    is at most ``roll_speed_deg_s`` (deg/s, Euclidean norm over the six joints)."""
    if objective == "singularity":
        phi = MinSingularValue("pose")
    elif objective == "joint_limits":
        phi = JointLimitDistance(kin.lower, kin.upper)
    else:
        raise ValueError(f"objective {objective!r}; allowed: {', '.join(OBJECTIVES)}")
    return Secondary(
        phi, PrescribedRate(1.0), clip_ratio=None, max_speed=math.radians(roll_speed_deg_s)
    )


def roll_scale(roll_total_deg: float, roll_step_deg: float, limit_deg: float) -> float:
    """The fraction in [0, 1] of ``roll_step_deg`` that keeps ``|roll_total + step|`` within
    ``limit_deg`` (a roll back towards zero is always allowed in full)."""
    after = roll_total_deg + roll_step_deg
    if abs(after) <= limit_deg or abs(after) < abs(roll_total_deg):
        return 1.0
    room = limit_deg - abs(roll_total_deg)
    return max(0.0, room / abs(roll_step_deg)) if roll_step_deg else 0.0
