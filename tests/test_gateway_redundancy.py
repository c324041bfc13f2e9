"""A/B: the PUMA's null-space probe roll (paper eq. 6) on the real emulator scan.

Same lockstep ring scan twice, with and without the redundancy term; the objective is the
smallest singular value of the 6x6 Jacobian (m/rad, the distance to the nearest
singularity, here the wrist's), evaluated offline at the joint angles each cycle used.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from tests.test_gateway_emulator import scan
from valter.kinematics import load_puma560_model
from valter.recording import read_recording


def _worst_sigma(recording) -> tuple[float, float]:
    """The worst (smallest) sigma_min over the scan and the largest |q5| distance, deg."""
    model, frame = load_puma560_model(wrist_limits=False)
    data = model.createData()
    rec = read_recording(recording, topics=["/gateway/correction"])
    sigmas, q5 = [], []
    for m in rec.messages[36:]:  # after the first second
        q = np.radians(m.data["joints_deg"])
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        sigmas.append(np.linalg.svd(J, compute_uv=False)[-1])
        q5.append(abs(m.data["joints_deg"][4]))
    return float(min(sigmas)), float(min(q5))


def test_null_space_roll_moves_away_from_the_singularity_standoff_unchanged(tmp_path):
    common = ("--roll-limit-deg", "4", "--roll-speed-deg-s", "10")
    with_roll = scan(tmp_path, 3, "--redundancy", *common, points=36, name="with")
    without = scan(tmp_path, 3, "--no-redundancy", *common, points=36, name="without")
    s_with, q5_with = _worst_sigma(with_roll.recording)
    s_without, q5_without = _worst_sigma(without.recording)
    e_with = with_roll.summary["standoff_rms_mm_settled"]
    e_without = without.summary["standoff_rms_mm_settled"]
    print(
        f"\nworst sigma_min: with roll {s_with:.5f}, without {s_without:.5f} m/rad; "
        f"smallest |q5|: {q5_with:.2f} vs {q5_without:.2f} deg; standoff RMS after 1 s: "
        f"{e_with} vs {e_without} mm"
    )
    assert s_with > s_without
    assert abs(e_with - e_without) < 0.05
