"""A/B: the PUMA's null-space probe roll (paper eq. 6) on the real emulator scan.

Same lockstep ring scan twice, with and without the redundancy term; the objective is the
smallest singular value of the probe frame's 6x6 Jacobian (m/rad, the distance to the
nearest singularity, here the wrist's; the gateway's ``Phi``), evaluated offline at the
joint angles each cycle used, with the offset's rotation and the beam tilt it causes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from tests.test_gateway_emulator import CYLINDER, scan
from valter.kinematics import load_puma560_model
from valter.paths import BEAM_TOOL, circles_program
from valter.recording import read_recording

POINTS = 36


@dataclass
class Figures:
    """Over the scan after its first second: sigma_min (m/rad) mean and worst, the
    smallest |q5| (deg); over all of it: the largest rotation offset (deg, the norm of the
    WORLD rotation vector of ALTER mode 3, R' = exp([r]) R, protocols/val2-alter.md
    MSG-15), the largest tilt of the beam it causes (the angle between the beam and the
    beam without the offset, deg) and the cycles clamped to the total cap."""

    sigma_mean: float
    sigma_worst: float
    q5_min: float
    rotation_max: float
    tilt_max: float
    total_clamped: int


def _figures(recording) -> Figures:
    program = circles_program(CYLINDER, rings=1, points_per_circle=POINTS, alter_mode=3)
    model, frame = load_puma560_model(tool=program.tool, wrist_limits=False)
    data = model.createData()
    rec = read_recording(recording, topics=["/gateway/cycle", "/gateway/correction"])
    cycles = [m.data for m in rec.messages if m.topic == "/gateway/cycle"]
    joints = [m.data["joints_deg"] for m in rec.messages if m.topic == "/gateway/correction"]
    sigmas, q5, rotations, tilts = [], [], [], []
    for k, (cycle, q) in enumerate(zip(cycles, joints, strict=True)):
        J = pin.computeFrameJacobian(model, data, np.radians(q), frame, pin.LOCAL_WORLD_ALIGNED)
        beam = data.oMf[frame].rotation @ np.asarray(BEAM_TOOL)
        r = np.radians(cycle["total"][3:])
        rotations.append(np.degrees(np.linalg.norm(r)))
        tilts.append(np.degrees(np.arccos(min(1.0, beam @ (pin.exp3(-r) @ beam)))))
        if k >= 36:  # after the first second
            sigmas.append(np.linalg.svd(J, compute_uv=False)[-1])
            q5.append(abs(q[4]))
    clamped = sum("total_clamped" in c["flags"] for c in cycles)
    return Figures(
        float(np.mean(sigmas)), float(min(sigmas)), float(min(q5)),
        float(max(rotations)), float(max(tilts)), clamped,
    )  # fmt: skip


def test_null_space_roll_raises_the_objective_stays_a_roll_standoff_unchanged(tmp_path):
    common = ("--roll-limit-deg", "4", "--roll-speed-deg-s", "10")
    with_roll = scan(tmp_path, 3, "--redundancy", *common, points=POINTS, name="with")
    without = scan(tmp_path, 3, "--no-redundancy", *common, points=POINTS, name="without")
    a, b = _figures(with_roll.recording), _figures(without.recording)
    e_with = with_roll.summary["standoff_rms_mm_settled"]
    e_without = without.summary["standoff_rms_mm_settled"]
    print(f"\nwith the roll: {a}\nwithout:       {b}")
    print(f"standoff RMS after 1 s: {e_with} vs {e_without} mm")
    assert a.sigma_mean > b.sigma_mean
    assert abs(e_with - e_without) < 0.05
    # the roll stays a roll about the beam while the ring turns the beam (outsider5
    # finding 3: a roll held about fixed WORLD axes became a tilt of the beam and ran the
    # rotation offset into the 4.5 deg cap)
    assert a.rotation_max < 4.0 + 0.3
    assert a.tilt_max < b.tilt_max + 0.3
    assert a.total_clamped == 0
