"""The rules of the simulated probe's numeric parameters
(:class:`~valter.sensors.probe_model.ProbeModel`, :class:`~valter.sensors.ascan.AScanModel`),
each with the words its error uses."""

from __future__ import annotations

import math
from collections.abc import Callable

#: A rule: the test a value must pass, and what is allowed, in words.
Rule = tuple[Callable[[float], bool], str]

POSITIVE: Rule = (lambda v: math.isfinite(v) and v > 0, "a positive number")
NON_NEGATIVE: Rule = (lambda v: math.isfinite(v) and v >= 0, "a number >= 0")
FRACTION: Rule = (lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")


def check(owner: object, rule: Rule, *names: str) -> None:
    """ValueError ``NAME is VALUE; allowed: ...`` for the first of the fields ``names`` of
    ``owner`` that ``rule`` refuses."""
    test, allowed = rule
    for name in names:
        value = getattr(owner, name)
        if not test(value):
            raise ValueError(f"{name} is {value!r}; allowed: {allowed}")
