"""The reply path is plain Python on numbers prepared in the slack (gateway/correction.py,
"Prepared in the slack, used in the reply"): answering a prepared request calls neither
numpy nor Pinocchio nor the surface estimator, whether a cap clamps or not, and the
numbers it works on are Python floats, also once the surface estimate is used (numpy's
ufuncs and scalar arithmetic are invisible to the profiler hook, hence the second test)."""

from __future__ import annotations

import sys

import pytest

from gateway.config import build_config
from gateway.correction import Corrector, Measurement
from gateway.linearize import tool_from_location
from tests.program_pose import program_pose
from valter.protocol import AlterMode, AlterStart

FORBIDDEN = ("numpy", "pinocchio", "valter/estimation", "valter/generator", "scipy")


@pytest.fixture(scope="module")
def pose():
    report, q = program_pose(5)
    return list(q), tool_from_location(report, q)


def _calls_during(fn) -> list[str]:
    seen: list[str] = []

    def profile(frame, event, arg):
        if event == "call":
            seen.append(frame.f_code.co_filename)
        elif event == "c_call":
            seen.append(f"{getattr(arg, '__module__', None) or ''}.{arg.__qualname__}")

    sys.setprofile(profile)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return seen


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
@pytest.mark.parametrize("standoff", [20.05, 45.0])  # inside the caps, and clamped
def test_a_prepared_reply_calls_no_numerical_library(pose, mode, standoff) -> None:
    q, tool = pose
    c = Corrector(build_config({}), AlterStart(AlterMode(mode)), tool)
    c.prepare_roll(q)
    c.linearize(q, 1)
    m = Measurement("probe", 1, 0, standoff, None, 0, 0.9)
    result = []
    calls = _calls_during(lambda: result.append(c.step(q, m, 1)))
    (correction,) = result
    assert correction.flags in ((), ("step_clamped",)), correction.flags
    assert (standoff > 40) == ("step_clamped" in correction.flags)
    bad = [name for name in calls if any(f in name for f in FORBIDDEN)]
    assert not bad, bad


def test_the_reply_path_works_on_python_floats_with_the_estimate_in_use() -> None:
    from bench.reply_golden import run

    seen = {"estimated": 0}

    def check(record, corrector) -> None:
        c = record.correction
        if c.incidence_deg is not None:
            seen["estimated"] += 1
        numbers = [*corrector.world_offset, c.predicted_mm, *(c.inputs or ())]
        assert all(type(x) is float for x in numbers), numbers

    run(3, cycles=160, each=check)
    assert seen["estimated"] > 10  # the estimator's prediction fed the replies
