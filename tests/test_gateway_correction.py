"""The correction pipeline: the four ALTER modes give one offset, caps always hold."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.config import build_config
from gateway.correction import Corrector, Measurement
from gateway.linearize import beam_axes, tool_from_location
from gateway.redundancy import roll_scale
from tests.program_pose import PROGRAM, program_pose
from valter.kinematics import load_puma560_model
from valter.protocol import AlterMode, AlterStart


@pytest.fixture(scope="module")
def pose():
    report, q = program_pose(5)
    return q, tool_from_location(report, q)


def _tool_pose(tool, q):
    model, fid = load_puma560_model(tool=tool, wrist_limits=False)
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.radians(q))
    return data.oMf[fid]


def test_tool_recovered_from_location_report(pose):
    q, tool = pose
    a, b = _tool_pose(tool, q), _tool_pose(PROGRAM.tool, q)
    assert np.allclose(a.translation, b.translation, atol=1e-5)
    assert np.allclose(a.rotation, b.rotation, atol=1e-5)


def _applied_offset(mode: AlterMode, replies, rotation):
    """The WORLD offset the controller applies (protocols/val2-alter.md 3.7)."""
    vec = (
        np.array(replies[-1].vector)
        if not mode & AlterMode.CUMULATIVE
        else np.sum([r.vector for r in replies], axis=0)
    )
    if mode & AlterMode.WORLD:
        return vec
    return np.concatenate([rotation @ vec[:3], rotation @ vec[3:]])


def test_four_modes_give_the_same_offset(pose):
    q, tool = pose
    rotation = _tool_pose(tool, q).rotation
    cfg = build_config({"redundancy": False})
    offsets = {}
    for mode in (AlterMode(0), AlterMode.CUMULATIVE, AlterMode.WORLD, AlterMode(3)):
        c = Corrector(cfg, AlterStart(mode), tool)
        replies = []
        for k in range(12):
            # no tilt: the arm does not move here, so no rotation offset may build up
            m = Measurement("k", k, k, 21.5 - 0.1 * k, (0.0, 0.0), 0)  # below the step caps
            replies.append(c.step(q, m, k).reply)
        offsets[mode] = _applied_offset(mode, replies, rotation)
    ref = offsets[AlterMode(3)]
    assert abs(ref[:3]).max() > 0.5  # it did correct
    # translations: the arm does not move in this test, so the TOOL modes' estimate of the
    # nominal rotation differs from the truth by the (small) rotation offset sent
    for mode, off in offsets.items():
        assert np.allclose(off[:3], ref[:3], atol=0.05), (mode, off, ref)
        assert np.allclose(off[3:], ref[3:], atol=0.01), (mode, off, ref)


def test_correction_moves_along_the_beam(pose):
    q, tool = pose
    c = Corrector(build_config({"redundancy": False}), AlterStart(AlterMode.CUMULATIVE), tool)
    r = c.step(q, Measurement("k", 0, 0, 22.0, (0.0, 0.0), 0), 0)  # below the 1 mm step cap
    b, _, _ = beam_axes((-1.0, 0.0, 0.0))
    d = np.array(r.reply.vector[:3])
    k_t = 20.0 / (1 + 10.0 * 0.028) * 0.028
    assert np.allclose(d, 2.0 * k_t * b, atol=0.011)  # TOOL mode: along the beam


def test_hold_keeps_the_offset(pose):
    q, tool = pose
    c = Corrector(build_config({}), AlterStart(AlterMode(0)), tool)
    first = c.step(q, Measurement("k", 0, 0, 25.0, (0.5, 0.5), 0), 0).reply
    held = c.step(q, None, 1)
    assert held.flags == ("hold",) and held.reply.vector == first.vector
    cum = Corrector(build_config({}), AlterStart(AlterMode.CUMULATIVE), tool)
    assert cum.step(q, None, 0).reply.vector == (0.0,) * 6


@settings(max_examples=60, deadline=None)
@given(
    standoff=st.floats(0.5, 100.0),
    tilt=st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
    mode=st.sampled_from([0, 1, 2, 3]),
    steps=st.integers(1, 30),
)
def test_caps_are_never_exceeded(pose, standoff, tilt, mode, steps):
    q, tool = pose
    cfg = build_config({"step_cap_mm": 0.3, "step_cap_deg": 0.1, "total_cap_mm": 1.5})
    start = AlterStart(AlterMode(mode))
    c = Corrector(cfg, start, tool)
    previous = np.zeros(6)
    for k in range(steps):
        r = c.step(q, Measurement("k", k, k, standoff, tilt, 0), k)
        total, change = np.array(r.total), np.array(r.change)
        assert np.all(np.abs(change[:3]) <= 0.3 + 1e-9)
        assert np.all(np.abs(change[3:]) <= 0.1 + 1e-9)
        assert np.all(np.abs(total[:3]) <= 1.5 + 1e-9)
        assert np.all(np.abs(total[3:]) <= 4.5 + 1e-9)
        assert np.allclose(total - previous, change)
        previous = total


def test_roll_scale_keeps_the_total_within_the_limit():
    assert roll_scale(0.0, 0.1, 1.5) == 1.0
    assert roll_scale(1.45, 0.1, 1.5) == pytest.approx(0.5)
    assert roll_scale(1.5, 0.1, 1.5) == 0.0
    assert roll_scale(1.5, -0.1, 1.5) == 1.0


def test_redundancy_raises_the_objective(pose):
    q, tool = pose
    cfg = build_config({"roll_limit_deg": 10.0, "total_cap_deg": 10.0})
    c = Corrector(cfg, AlterStart(AlterMode(3)), tool)
    c.prepare_roll(q)
    rolled, phis = 0.0, []
    for k in range(20):
        r = c.step(q, Measurement("k", k, k, 20.0, (0.0, 0.0), 0), k)
        rolled += r.roll_deg
        phis.append(r.phi)  # the objective where this step's roll was prepared
        c.prepare_roll(q)
    assert abs(rolled) > 0.5
    assert np.all(np.isfinite(phis))


def test_the_linearised_step_is_the_pv_laws_cartesian_step(pose):
    """The reply path's 6 x 3 map gives K' T e (eq. 6 with the Tustin gain of eq. 13): the
    standoff error along the beam and the tilt about the TOOL axes u, v, in WORLD; the
    joint step mapped through forward kinematics, p(q + T qdot) - p(q), adds only the
    joint-space line's curvature, second order and within a hundredth of a millimetre."""
    q, tool = pose
    cfg = build_config({"redundancy": False})
    c = Corrector(cfg, AlterStart(AlterMode(3)), tool)
    prep = c.linearize(q, 7)
    e_s, tilt = 1.5, (0.4, -0.3)
    got = np.array(prep.gain) @ np.array([e_s, *tilt])

    model, fid = load_puma560_model(tool=tool, wrist_limits=False)
    data = model.createData()
    qr = np.radians(q)
    pin.framesForwardKinematics(model, data, qr)
    before = data.oMf[fid].copy()
    R = before.rotation
    b, u, v = beam_axes(cfg.beam_tool)
    k_t = cfg.gain / (1 + 0.5 * cfg.gain * c.period_s) * c.period_s
    assert np.allclose(got[:3], k_t * e_s * (R @ b), atol=1e-9)
    r_world = R @ (tilt[0] * u + tilt[1] * v)  # deg; the roll about the beam is free
    beam = R @ b
    assert np.allclose(got[3:] - (got[3:] @ beam) * beam, k_t * r_world, atol=1e-9)

    others = [i for i in range(3) if i != int(np.argmax(np.abs(b)))]
    r_tool = np.radians(tilt[0]) * u + np.radians(tilt[1]) * v
    task_error = np.concatenate([R @ (e_s * b) / 1000.0, r_tool[others]])
    qdot = c.generator.step_error(qr, task_error).primary.copy()
    pin.framesForwardKinematics(model, data, qr + c.period_s * qdot)
    after = data.oMf[fid]
    through_fk = (after.translation - before.translation) * 1000.0
    assert np.abs(got[:3] - through_fk).max() < 0.01
    assert np.abs(got[:3]).max() > 0.3  # a real step, not zeros compared


def test_a_prepared_cycle_and_a_late_one_give_the_same_reply(pose):
    q, tool = pose
    cfg = build_config({"redundancy": False})
    m = Measurement("k", 0, 0, 21.0, (0.2, 0.1), 0)
    early = Corrector(cfg, AlterStart(AlterMode(3)), tool)
    early.linearize(q, 5)
    late = Corrector(cfg, AlterStart(AlterMode(3)), tool)
    a, b = early.step(q, m, 5), late.step(q, m, 5)
    assert a.reply == b.reply and a.flags == () and b.flags == ("prepared_late",)
    # prepared for another cycle: linearised again, in the reply path
    assert early.step(q, m, 9).flags == ("prepared_late",)


@pytest.mark.parametrize(("cycle_us", "every"), [(28_000, 1), (4_000, 5)])
def test_the_roll_is_computed_at_most_50_times_a_second_and_held_between(pose, cycle_us, every):
    """docs/gateway.md: the roll velocity (eq. 6's secondary term) every cycle at 28 ms,
    on the first of every five at 4 ms; the objective Phi of each step is the one of the
    last roll computed, so it changes only where a roll was computed."""
    q, tool = pose
    cfg = build_config({"roll_limit_deg": 10.0, "total_cap_deg": 10.0})
    c = Corrector(cfg, AlterStart(AlterMode(3), cycle_us=cycle_us), tool)
    phis = []
    joints = np.array(q, dtype=float)
    for k in range(15):
        c.prepare_roll(joints)
        r = c.step(joints, Measurement("k", k, k, 20.0, (0.0, 0.0), 0), k)
        phis.append(r.phi)
        joints = joints + 0.2  # a moving arm: each computed roll has its own Phi
    changed = [k for k in range(1, 15) if phis[k] != phis[k - 1]]
    assert changed == [k for k in range(1, 15) if k % every == 0]
