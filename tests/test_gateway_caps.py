"""The caps hold as vectors, not only per component (issue 11: a 10 mm cap allowed a
17 mm offset along a diagonal)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.caps import clamp_to_caps
from gateway.config import build_config
from gateway.correction import Corrector, Measurement
from gateway.linearize import tool_from_location
from tests.program_pose import program_pose
from valter.protocol import AlterMode, AlterStart

STEP = (100, 100, 100, 250, 250, 250)  # 1 mm, 0.25 deg in wire counts
CAP = (1000, 1000, 1000, 4500, 4500, 4500)  # 10 mm, 4.5 deg

counts = st.integers(-20000, 20000)


def _norm(v) -> float:
    return math.sqrt(sum(x * x for x in v))


@settings(max_examples=400, deadline=None)
@given(st.lists(counts, min_size=6, max_size=6), st.lists(counts, min_size=6, max_size=6))
def test_no_wish_breaks_a_cap(start, wanted):
    # start from an offset the caps allow (the previous reply), whatever it wished
    previous, _, _ = clamp_to_caps([0] * 6, start, CAP, CAP)
    total, _, _ = clamp_to_caps(previous, wanted, STEP, CAP)
    for i in (0, 3):
        change = [t - p for t, p in zip(total[i : i + 3], previous[i : i + 3], strict=True)]
        assert _norm(change) <= STEP[i] + 1e-9
        assert _norm(total[i : i + 3]) <= CAP[i] + 1e-9
        assert all(abs(c) <= STEP[i] for c in change)
        assert all(abs(t) <= CAP[i] for t in total[i : i + 3])


def _plain_projection(previous, wanted, step, cap):
    """The clamp as first written (issue 11), per component then per vector with float
    norms: the reply path's integer version must give exactly this, or replies change."""
    total, clamped_step, clamped_total = [], False, False
    for before, want, limit, c in zip(previous, wanted, step, cap, strict=True):
        change = min(max(want - before, -limit), limit)
        clamped_step |= change != want - before
        after = min(max(before + change, -c), c)
        clamped_total |= after != before + change
        total.append(after)
    for i in (0, 3):
        before, after = previous[i : i + 3], total[i : i + 3]
        change = [a - b for a, b in zip(after, before, strict=True)]
        if _norm(change) > step[i]:
            clamped_step = True
            f = step[i] / _norm(change)
            after = [b + int(d * f) for b, d in zip(before, change, strict=True)]
        if _norm(after) > cap[i]:
            clamped_total = True
            f = cap[i] / _norm(after)
            after = [int(a * f) for a in after]
        change = [a - b for a, b in zip(after, before, strict=True)]
        ok = (
            _norm(change) <= step[i]
            and _norm(after) <= cap[i]
            and all(abs(d) <= s for d, s in zip(change, step[i : i + 3], strict=True))
            and all(abs(a) <= c for a, c in zip(after, cap[i : i + 3], strict=True))
        )
        total[i : i + 3] = after if ok else list(before)
    return total, clamped_step, clamped_total


near = st.integers(-1100, 1100) | st.integers(-4700, 4700) | counts
limits = st.tuples(st.integers(1, 300), st.integers(1, 5000))


@settings(max_examples=1500, deadline=None)
@given(
    st.lists(near, min_size=6, max_size=6),
    st.lists(near, min_size=6, max_size=6),
    st.lists(limits, min_size=2, max_size=2),
    st.booleans(),
)
def test_the_clamp_is_the_plain_projection(start, wanted, parts, from_inside):
    (s_t, c_t), (s_r, c_r) = parts
    step, cap = (s_t,) * 3 + (s_r,) * 3, (c_t,) * 3 + (c_r,) * 3
    previous = clamp_to_caps([0] * 6, start, cap, cap)[0] if from_inside else start
    assert clamp_to_caps(previous, wanted, step, cap) == _plain_projection(
        previous, wanted, step, cap
    )


def test_a_wish_on_the_ball_is_sent_and_one_count_beyond_is_not():
    # 3-4-5: a change of norm exactly 100 counts meets a 100-count step cap, 101 breaks it
    assert clamp_to_caps([0] * 6, [60, 80, 0, 0, 0, 0], STEP, CAP)[1:] == (False, False)
    total, step_clamped, _ = clamp_to_caps([0] * 6, [60, 81, 0, 0, 0, 0], STEP, CAP)
    assert step_clamped and _norm(total[:3]) <= 100


def test_a_wish_inside_the_caps_is_sent_as_is():
    assert clamp_to_caps([0] * 6, [50, -50, 20, 100, 0, -100], STEP, CAP) == (
        [50, -50, 20, 100, 0, -100],
        False,
        False,
    )


def test_a_diagonal_step_is_clamped_on_its_length():
    total, step_clamped, total_clamped = clamp_to_caps([0] * 6, [100, 100, 100, 0, 0, 0], STEP, CAP)
    assert step_clamped and not total_clamped
    assert _norm(total[:3]) <= 100 and _norm(total[:3]) > 95  # the nearest point, not zero


def test_the_corrector_keeps_a_diagonal_offset_within_the_configured_cap():
    """From the docs alone: ``total_cap_mm = 10`` bounds the offset; at a via point where
    the probe's beam is diagonal in WORLD X-Y, a large standoff error drives the WORLD
    offset into the cap along that diagonal."""
    report, q = program_pose(3)
    tool = tool_from_location(report, q)
    cfg = build_config({"redundancy": False, "total_cap_mm": 10.0})
    for mode in (AlterMode.WORLD, AlterMode.WORLD | AlterMode.CUMULATIVE):
        c = Corrector(cfg, AlterStart(mode), tool)
        worst = 0.0
        for k in range(200):
            r = c.step(q, Measurement("k", k, k, 60.0, (0.0, 0.0), 0), k)
            worst = max(worst, float(np.linalg.norm(r.total[:3])))
        assert min(abs(r.total[0]), abs(r.total[1])) > 5.0, r.total  # along the diagonal
        assert 9.9 <= worst <= 10.0 + 1e-9, (mode, worst)
