"""A reply computed ahead (gateway.correction: Corrector.propose) is the reply the request
would have been given: the same replies, records and state with or without it, and it is
not used when its sample, its cycle or the corrector's state is no longer the one it was
computed from."""

from __future__ import annotations

import pytest

from gateway.config import build_config
from gateway.correction import Corrector, Measurement
from gateway.linearize import tool_from_location
from tests.program_pose import program_pose
from valter.protocol import AlterMode, AlterStart


@pytest.fixture(scope="module")
def pose():
    report, q = program_pose(5)
    return q, tool_from_location(report, q)


def _corrector(pose, mode: AlterMode = AlterMode.CUMULATIVE | AlterMode.WORLD) -> Corrector:
    q, tool = pose
    c = Corrector(build_config({}), AlterStart(mode), tool)
    c.prepare_roll(q)
    c.linearize(q, 0)
    return c


def _sample(k: int, tilt: bool) -> Measurement:
    """A single transducer (no tilt: the estimator's surface terms) or the tripod."""
    return Measurement("k", k, k, 21.0 + 0.4 * (k % 5), (0.3, -0.2) if tilt else None, k)


def _run(pose, ahead: bool, mode: AlterMode, tilt: bool, n: int = 40):
    """The reply path's order: step k, then in the slack the roll and the linearisation
    for k + 1, then (wall clock, at the cut-off) k + 1 proposed with its sample."""
    q, _ = pose
    c = _corrector(pose, mode)
    out = []
    for k in range(n):
        m = None if k % 13 == 7 else _sample(k, tilt)  # a hold now and then
        if ahead and m is not None:
            c.propose(m)
        out.append(c.step(q, m, k))
        c.prepare_roll(q)
        c.linearize(q, k + 1)
    return c, out


@pytest.mark.parametrize("mode", [AlterMode(0), AlterMode(3)], ids=["tool-absolute", "world-cum"])
@pytest.mark.parametrize("tilt", [False, True], ids=["single", "tripod"])
def test_a_reply_computed_ahead_is_the_reply_computed_at_the_request(pose, mode, tilt) -> None:
    plain, replies = _run(pose, False, mode, tilt)
    ahead, replies_ahead = _run(pose, True, mode, tilt)
    assert replies_ahead == replies  # replies, offsets, inputs, flags: every field
    assert (ahead.total, ahead.world_offset) == (plain.total, plain.world_offset)
    assert ahead.roll_total_deg == plain.roll_total_deg
    holds = sum(r.flags == ("hold",) for r in replies)
    assert plain.ahead_used == 0 and ahead.ahead_used == len(replies) - holds
    assert any(r.reply.vector != (0.0,) * 6 for r in replies)  # it did correct


def test_a_reply_computed_ahead_is_dropped_when_what_it_came_from_changed(pose) -> None:
    q, _ = pose
    m, other = _sample(0, False), _sample(0, False)  # equal values, another sample
    reference = _corrector(pose).step(q, m, 0)

    c = _corrector(pose)
    c.propose(m)
    assert c.step(q, other, 0) == reference and c.ahead_used == 0  # another sample

    c = _corrector(pose)
    c.propose(m)
    c.prepare_roll(q)  # the roll velocity (and Phi) changed after it was computed
    assert c.step(q, m, 0) == reference and c.ahead_used == 0

    c = _corrector(pose)
    c.propose(m)
    late = c.step(q, m, 1)  # not the cycle prepared for: prepared now
    assert late.flags == ("prepared_late",) and c.ahead_used == 0

    c = _corrector(pose)
    c.propose(m)
    assert c.step(q, m, 0) == reference and c.ahead_used == 1
    c.step(q, m, 0)
    assert c.ahead_used == 1  # used once: the state moved on with it
