"""Forward kinematics and Jacobians of the driven frame, the generator's one view of a robot.

Both providers fill the same attributes after :meth:`update`:

- ``q`` (n,) joint angles in rad,
- ``position`` (3,) frame origin in m, WORLD,
- ``rotation`` (3, 3) frame orientation, columns = frame axes in WORLD,
- ``J6`` (6, n) frame Jacobian in Pinocchio's LOCAL_WORLD_ALIGNED convention: rows 0-2 the
  linear velocity of the frame origin (m/s per rad/s), rows 3-5 the angular velocity
  (rad/s per rad/s), both in WORLD coordinates.

:class:`FrameKinematics` works for any Pinocchio model; :class:`PlanarArmKinematics` is the
closed form of the paper's eq. (18)-(19), the fast path for the planar arm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin


class FrameKinematics:
    """Kinematics of frame ``frame`` of a Pinocchio ``model`` (nq == nv, revolute or prismatic)."""

    def __init__(self, model: pin.Model, frame: str) -> None:
        if model.nq != model.nv:
            raise ValueError(
                f"model {model.name!r} has nq={model.nq} != nv={model.nv}; the generator "
                "needs joints whose configuration is their angle (revolute/prismatic)"
            )
        if not model.existFrame(frame):
            names = ", ".join(f.name for f in model.frames)
            raise ValueError(f"unknown frame {frame!r} of model {model.name!r}; allowed: {names}")
        self.model = model
        self.frame = frame
        self.frame_id = model.getFrameId(frame)
        self.data = model.createData()
        self.n = model.nv
        self.q = np.zeros(self.n)
        self.J6 = np.zeros((6, self.n))
        # Live views of data.oMf[frame]: computeFrameJacobian refreshes them in place.
        placement = self.data.oMf[self.frame_id]
        self.position = placement.translation
        self.rotation = placement.rotation
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self.serial_revolute = _is_serial_revolute(model, self.frame_id)

    def update(self, q: np.ndarray) -> None:
        """Evaluate at ``q`` (rad): fills ``q``, ``J6``, ``position``, ``rotation``."""
        self.q[:] = q
        # computeFrameJacobian runs the forward kinematics and updates data.oMf[frame],
        # which ``position`` and ``rotation`` view.
        self.J6 = pin.computeFrameJacobian(
            self.model, self.data, self.q, self.frame_id, pin.LOCAL_WORLD_ALIGNED
        )

    def spawn(self) -> FrameKinematics:
        """An independent copy (own data), for evaluations that must not disturb this one."""
        return FrameKinematics(self.model, self.frame)


class PlanarArmKinematics:
    """The paper's planar arm in closed form, eq. (18) for G(q) and eq. (19) for J(q).

    Link lengths in m; joints turn about WORLD z; the tip frame's x axis points along the
    last link. Equivalent to :class:`FrameKinematics` on :func:`robots.planar_arm`.
    """

    serial_revolute = True

    def __init__(self, lengths: Sequence[float] = (1.0, 1.0, 1.0, 1.0)) -> None:
        self.lengths = [float(v) for v in lengths]
        if len(self.lengths) < 2 or any(not math.isfinite(v) or v <= 0 for v in self.lengths):
            raise ValueError(
                f"link lengths must be >= 2 positive finite values in m, got {lengths}"
            )
        self.n = len(self.lengths)
        self.q = np.zeros(self.n)
        self.J6 = np.zeros((6, self.n))
        self.J6[5, :] = 1.0
        self.position = np.zeros(3)
        self.rotation = np.eye(3)
        self.lower = np.full(self.n, -2.0 * math.pi)
        self.upper = np.full(self.n, 2.0 * math.pi)
        self._xs = [0.0] * self.n
        self._ys = [0.0] * self.n

    def update(self, q: np.ndarray) -> None:
        """Evaluate eq. (18)-(19) at ``q`` (rad)."""
        self.q[:] = q
        angle = 0.0
        xs, ys, lengths = self._xs, self._ys, self.lengths
        for i, qi in enumerate(self.q.tolist()):
            angle += qi
            xs[i] = lengths[i] * math.cos(angle)
            ys[i] = lengths[i] * math.sin(angle)
        # Column j of eq. (19) sums the link vectors from link j to the tip.
        sx = sy = 0.0
        J = self.J6
        for j in range(self.n - 1, -1, -1):
            sx += xs[j]
            sy += ys[j]
            J[0, j] = -sy
            J[1, j] = sx
        self.position[0] = sx
        self.position[1] = sy
        c, s = math.cos(angle), math.sin(angle)
        self.rotation[0, 0] = c
        self.rotation[0, 1] = -s
        self.rotation[1, 0] = s
        self.rotation[1, 1] = c

    def spawn(self) -> PlanarArmKinematics:
        """An independent copy, for evaluations that must not disturb this one."""
        return PlanarArmKinematics(self.lengths)


def _is_serial_revolute(model: pin.Model, frame_id: int) -> bool:
    """True when joints 1..n are 1-dof revolute, each the child of the last, carrying the frame."""
    for j in range(1, model.njoints):
        joint = model.joints[j]
        # Revolute joint models are JointModelR* (RX, RZ, RevoluteUnaligned, ...).
        if joint.nq != 1 or not joint.shortname().startswith("JointModelR"):
            return False
        if model.parents[j] != j - 1:
            return False
    return model.frames[frame_id].parentJoint == model.njoints - 1


def jacobian_derivatives(J6: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """dJ6/dq_k for a serial chain of revolute joints, from the LOCAL_WORLD_ALIGNED Jacobian.

    Returns ``out[k] = dJ6/dq_k`` (shape (n, 6, n)). With column j = [v_j; z_j] (v_j linear,
    z_j the joint axis, WORLD): dv_j/dq_k = z_k x v_j and dz_j/dq_k = z_k x z_j for k <= j,
    and dv_j/dq_k = z_j x v_k, dz_j/dq_k = 0 for k > j (the standard kinematic Hessian).
    """
    n = J6.shape[1]
    if out is None:
        out = np.empty((n, 6, n))
    v = J6[:3].T
    z = J6[3:].T
    zv = _cross(z[:, None, :], v[None, :, :])  # [k, j] = z_k x v_j
    zz = _cross(z[:, None, :], z[None, :, :])
    upper = (np.arange(n)[:, None] <= np.arange(n)[None, :])[..., None]  # k <= j
    out[:, :3, :] = np.where(upper, zv, zv.transpose(1, 0, 2)).transpose(0, 2, 1)
    out[:, 3:, :] = np.where(upper, zz, 0.0).transpose(0, 2, 1)
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis, broadcasting (np.cross costs ~10 us a call in moveaxis)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
