"""The reply path gives the same replies whatever the timing of the loop around it:
whether the after-reply work ran before the next request arrived or one read held
several requests (gateway/reply.py). The lockstep demo's determinism rests on it."""

from __future__ import annotations

import pytest

from gateway.config import build_config
from gateway.correction import Measurement
from gateway.feedback import JointFeedback
from gateway.reply import ReplyPath
from tests.program_pose import program_pose
from valter.protocol import AlterMode, AlterStart, CycleRequest

FIRST = 5


@pytest.fixture(scope="module")
def session():
    report, q = program_pose(5)
    # two feedback joints per request, joints turning: the carry-forward matters
    requests = []
    for k in range(30):
        first = (2 * k) % 6
        joints = [q[first + i] + 0.3 * (k + 1) * (first + i + 1) for i in range(2)]
        requests.append(CycleRequest(FIRST + k, first_joint=first, joints=tuple(joints)))
    return report, requests


def _start() -> AlterStart:
    return AlterStart(AlterMode.CUMULATIVE | AlterMode.WORLD, first_cycle=FIRST)


def _measurement(k: int) -> Measurement:
    return Measurement("probe", k, FIRST + k - 1, 20.0 + 0.4 * ((k % 5) - 2), None, 0)


def _replies(session, grouping: int, steps: int | None = None) -> list[bytes]:
    """Answer the requests ``grouping`` at a time, as if each group came in one read and
    the after-reply work ran only after the whole group was answered (``steps``: only that
    many of its halves, the next request then coming before the rest)."""
    report, requests = session
    path = ReplyPath(build_config({}), JointFeedback())
    path.on_start(_start(), 0.005)
    path.on_location(report)
    out = []
    for i in range(0, len(requests), grouping):
        for k in range(i, min(i + grouping, len(requests))):
            answered = path.on_request(requests[k], 0, _measurement(k), ())
            assert answered is not None
            out.append(answered[0].encode())
        if steps is None:
            path.prepare_next()
        else:
            for _ in range(steps):
                path.prepare_step()
    return out


def test_same_replies_whether_the_slack_ran_between_requests_or_not(session) -> None:
    one_by_one = _replies(session, 1)
    assert len(set(one_by_one)) > 1  # the test exercises corrections, not holds
    assert _replies(session, 2) == one_by_one
    assert _replies(session, 3) == one_by_one


def test_same_replies_when_a_request_comes_between_the_halves_of_the_preparation(
    session,
) -> None:
    """The slack prepares the next cycle in two items (the redundancy term, then the
    linearisation); a request read between them, or before either, gets the same reply."""
    one_by_one = _replies(session, 1)
    assert _replies(session, 1, steps=1) == one_by_one
    assert _replies(session, 1, steps=0) == one_by_one
    assert _replies(session, 2, steps=1) == one_by_one


def test_a_request_is_answered_at_its_own_joints_not_a_later_ones(session) -> None:
    report, requests = session
    path = ReplyPath(build_config({}), JointFeedback())
    path.on_start(_start(), 0.005)
    path.on_location(report)
    first = path.on_request(requests[0], 0, _measurement(0), ())
    second = path.on_request(requests[1], 0, _measurement(1), ())
    assert first is not None and second is not None
    a, b = first[1].joints, second[1].joints
    assert a[0:2] == pytest.approx(requests[0].joints)  # joints 1-2 from request 0
    assert b[2:4] == pytest.approx(requests[1].joints)  # joints 3-4 from request 1
    assert a[2:4] != pytest.approx(b[2:4])


def test_the_warm_up_changes_no_reply(session) -> None:
    """warm_up (run at the gateway's start) loads what the first corrector needs and
    leaves nothing behind: the replies are those of a path that was never warmed."""
    cold = _replies(session, 1)
    report, requests = session
    path = ReplyPath(build_config({}), JointFeedback())
    path.warm_up()
    assert path.corrector is None and path.start is None
    path.on_start(_start(), 0.005)
    path.on_location(report)
    warm = []
    for k, request in enumerate(requests):
        answered = path.on_request(request, 0, _measurement(k), ())
        assert answered is not None
        warm.append(answered[0].encode())
        path.prepare_next()
    assert warm == cold
