"""ALTER on the controller: each mode moves the tool by the expected amount, the tool-frame
flaw, the limits, the timeout stop, internal ALTOUT; real PUMA 560 kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from emulator.controller import Controller
from emulator.events import AlterEnded, AlterStarted, ControllerError, CycleResult, ProgramEnded
from emulator.offset import MISSING, AlterIncrement, rotation_from_vector
from valter.kinematics import Location, Puma560
from valter.protocol.messages import AlterMode, EndReason, ErrorCode, Status

LOCS = """
.LOCATIONS
a 550 -150 500 90 0 0
a2 550 -150 500 90 0 90
b 550 50 500 90 0 0
.END
"""
A = Location(550, -150, 500, 90, 0, 0)
STEP = AlterIncrement(0.5, -0.3, 0.2, 0.1, 0.05, -0.2)
TOTAL = np.array(STEP) * 10


def make(body: str, **options) -> Controller:
    controller = Controller(Puma560(wrist_limits=False), **options)
    controller.load(f".PROGRAM t()\nMOVE a\nBREAK\n{body}\n.END\n{LOCS}", "t.v2")
    controller.execute("t")
    return controller


def drive(controller: Controller, data, limit: int = 2000) -> list[CycleResult]:
    """Run to the end; ``data(k, last)`` gives the k-th (1-based) ALTER cycle's data."""
    results: list[CycleResult] = []
    k = 0
    while controller.running:
        assert len(results) < limit
        last = results[-1] if results else None
        external = None
        if last is not None and last.alter_active:
            k += 1
            external = data(k, last)
        results.append(controller.step(external))
    return results


def events(results, kind):
    return [e for r in results for e in r.events if isinstance(e, kind)]


def pose(controller: Controller) -> tuple[np.ndarray, np.ndarray]:
    m = controller.robot.fk_matrix(np.radians(controller.actual))
    return m[:3, 3] * 1e3, m[:3, :3]


def cumulative(k, _last):
    return STEP if k <= 10 else AlterIncrement()


def non_cumulative(k, _last):
    # the whole offset each cycle: ramps up to TOTAL in 10 cycles, then is repeated
    return AlterIncrement(*(TOTAL * min(k, 10) / 10))


@pytest.mark.parametrize(
    ("mode", "data"),
    [
        (AlterMode.CUMULATIVE | AlterMode.WORLD, cumulative),
        (AlterMode.WORLD, non_cumulative),
        (AlterMode.CUMULATIVE, cumulative),
        (AlterMode(0), non_cumulative),
    ],
)
def test_each_mode_moves_the_tool_by_the_expected_amount(mode, data):
    c = make(f"ALTON {int(mode)}\nDELAY 2\nALTOFF")
    results = drive(c, data)
    assert events(results, ProgramEnded) == [ProgramEnded("T", "completed")]
    started = events(results, AlterStarted)
    assert [(s.mode, s.internal) for s in started] == [(mode, False)]
    assert events(results, AlterEnded)[0].reason is EndReason.PROGRAM
    p, r = pose(c)
    r_a = A.rotation()
    turn = np.array(rotation_from_vector(*TOTAL[3:]))
    if mode & AlterMode.WORLD:
        np.testing.assert_allclose(p, np.array(A.as_tuple()[:3]) + TOTAL[:3], atol=1e-6)
        np.testing.assert_allclose(r, turn @ r_a, atol=1e-9)
    else:
        np.testing.assert_allclose(p, np.array(A.as_tuple()[:3]) + r_a @ TOTAL[:3], atol=1e-6)
        np.testing.assert_allclose(r, r_a @ turn, atol=1e-9)
    # TOOL and WORLD differ for this pose (approach along WORLD +X)
    assert np.linalg.norm(r_a @ TOTAL[:3] - TOTAL[:3]) > 1.0


def test_cumulative_sums_and_non_cumulative_keeps_the_latest():
    same = AlterIncrement(1.0, 0, 0, 0, 0, 0)
    for mode, expected in ((3, 20.0), (2, 1.0)):
        c = make(f"ALTON {mode}\nDELAY 1\nALTOFF")
        # the same data for 20 cycles: summed when cumulative; repeated, it stays the offset
        repeat = mode == 2
        drive(c, lambda k, _last, r=repeat: same if k <= 20 or r else AlterIncrement())
        assert pose(c)[0][0] == pytest.approx(550 + expected, abs=1e-6)


def tool_x_while_resting(k, last):
    return AlterIncrement(1.0) if not last.status & Status.MOVING else AlterIncrement()


@pytest.mark.parametrize("flaw", [False, True])
def test_tool_frame_flaw_resolves_in_the_frame_at_alter_start(flaw):
    c = make("ALTON 1\nMOVES a2\nDELAY 0.28\nALTOFF", tool_frame_flaw=flaw)
    results = drive(c, tool_x_while_resting)
    applied = sum(1 for r in results if r.alter_active and not r.status & Status.MOVING) - 1
    assert applied > 5
    a2 = Location(550, -150, 500, 90, 0, 90)
    frame = A.rotation() if flaw else a2.rotation()
    expected = np.array(a2.as_tuple()[:3]) + frame @ (applied, 0.0, 0.0)
    np.testing.assert_allclose(pose(c)[0], expected, atol=1e-6)
    np.testing.assert_allclose(pose(c)[1], a2.rotation(), atol=1e-9)


def test_step_and_total_clamps():
    c = make("ALTON 3\nDELAY 1\nALTOFF")
    results = drive(c, lambda k, _last: AlterIncrement(5.0, 0, 0, 0, 0, 1.0))
    flags = [r.status for r in results if r.alter_active][1:]
    assert all(f & Status.STEP_CLAMPED for f in flags)
    assert not flags[0] & Status.TOTAL_CLAMPED and flags[-1] & Status.TOTAL_CLAMPED
    p, r = pose(c)
    assert p[0] == pytest.approx(550 + 20.0, abs=1e-6)  # the total limit, 2 mm per cycle
    np.testing.assert_allclose(r, np.array(rotation_from_vector(0, 0, 5)) @ A.rotation(), atol=1e-9)


@pytest.mark.parametrize("mode", [3, 2])
def test_missing_replies_are_tolerated_then_time_out(mode):
    c = make(f"ALTON {mode}\nDELAY 2\nALTOFF", timeout_cycles=3)

    def data(k, _last):
        if k <= 2:
            return AlterIncrement(0.5 * (k if mode == 2 else 1))
        return MISSING if k != 6 else None  # None counts as MISSING

    results = drive(c, data)
    active = [r for r in results if r.alter_active or r.events]
    flags = [r.status & Status.REPLY_MISSED for r in active]
    missed = [r for r in active if r.status & Status.REPLY_MISSED]
    assert len(missed) == 3 and sum(map(bool, flags)) == 3
    # the offset is kept while replies are missing: 1 mm either way
    for r in missed:
        assert c.robot.fk(r.actual).x == pytest.approx(551.0, abs=1e-6)
    errors = events(results, ControllerError)
    assert [e.code for e in errors] == [ErrorCode.REPLY_TIMEOUT]
    assert errors[0].message.startswith("*ALTER communication time-out*: 4 consecutive")
    assert errors[0].arg == 4
    assert events(results, AlterEnded)[0].reason is EndReason.ERROR
    assert events(results, ProgramEnded) == [ProgramEnded("T", "error")]
    stopped = results[-1]
    assert not stopped.alter_active and stopped.setpoint == missed[-1].setpoint
    assert c.status().state == "stopped by error"


def test_internal_altout_once_per_cycle():
    body = "ALTON INTERNAL 3\nFOR i = 1 TO 10\nALTOUT 1, 0, 0, 0, 0, 0\nEND\nALTOFF\nTYPE i"
    c = make(body)
    results = drive(c, lambda k, _last: pytest.fail("internal ALTER asks the host for nothing"))
    start = next(i for i, r in enumerate(results) if events([r], AlterStarted))
    end = next(i for i, r in enumerate(results) if events([r], AlterEnded))
    assert end - start == 10  # ten ALTOUTs, one per 28 ms cycle
    assert events(results, AlterStarted)[0].internal
    assert pose(c)[0][0] == pytest.approx(560.0, abs=1e-6)


def test_alter_during_a_straight_line_and_host_end_mid_motion():
    c = make('ALTON 2\nMOVES b\nBREAK\nTYPE "after"')
    offset = AlterIncrement(0, 0, 1.0)
    results, k = [], 0
    while c.running:
        if results and results[-1].alter_active:
            k += 1
            if k == 10:
                c.end_alter()
        results.append(c.step(offset))
    assert [e.reason for e in events(results, AlterEnded)] == [EndReason.HOST_REQUEST]
    assert events(results, ProgramEnded) == [ProgramEnded("T", "completed")]
    np.testing.assert_allclose(pose(c)[0], (550, 50, 501), atol=1e-6)


def test_alter_start_event_carries_the_limits():
    c = make("ALTON 2\nALTOFF", timeout_cycles=5)
    started = events(drive(c, lambda k, _last: AlterIncrement()), AlterStarted)[0]
    assert started.timeout_cycles == 5 and started.cycle_s == 0.028
    assert started.limits == c.alter_limits and started.mode is AlterMode.WORLD


def test_alter_during_a_joint_interpolated_move():
    c = make("ALTON 2\nMOVE b\nALTOFF")
    results = drive(c, lambda k, _last: AlterIncrement(0, 0, min(k, 10) * 0.5))
    assert events(results, ProgramEnded) == [ProgramEnded("T", "completed")]
    np.testing.assert_allclose(pose(c)[0], (550, 50, 505), atol=1e-6)
    np.testing.assert_allclose(pose(c)[1], A.rotation(), atol=1e-9)


@pytest.mark.parametrize(
    "field, bad",
    [("step_mm", 20.48), ("step_deg", 2.048), ("total_mm", 655.36), ("total_deg", 65.536),
     ("step_mm", 0.0), ("total_deg", float("nan"))],
)  # fmt: skip
def test_alter_limits_stay_within_what_alter_start_can_announce(field, bad):
    """docs/emulator.md's table of --step-limit-* and --total-limit-*: the controller's one
    set of limits (external and internal ALTER alike) is refused outside those ranges,
    naming the field and what is allowed."""
    from emulator.offset import AlterLimits

    with pytest.raises(ValueError, match=rf"'{field}' is .*; allowed: finite number in \["):
        AlterLimits(**{field: bad})
