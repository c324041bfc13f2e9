"""valter.allocator, from its docstring: the arena cap is refused below 1 and taken by
glibc; the periodic trim runs at most once a period and counts what it did."""

from __future__ import annotations

import platform

import pytest

from valter import allocator


def test_an_arena_cap_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="arenas 0; allowed: >= 1"):
        allocator.limit_arenas(0)


def test_glibc_takes_the_cap_and_trims() -> None:
    assert platform.libc_ver()[0] == "glibc"  # the machines valter is built and tested on
    assert allocator.limit_arenas(allocator.GATEWAY_ARENAS) is True
    assert isinstance(allocator.trim(), bool)


def test_the_periodic_trim_runs_once_a_period(monkeypatch) -> None:
    now = [1000.0]
    monkeypatch.setattr(allocator.time, "monotonic", lambda: now[0])
    calls = []
    monkeypatch.setattr(allocator, "trim", lambda: calls.append(now[0]) or True)
    item = allocator.PeriodicTrim(period_s=60.0)
    assert item() is False and calls == []  # not yet a period since it was made
    now[0] += 59.9
    item()
    assert calls == []
    now[0] += 0.2
    item()
    item()
    assert calls == [pytest.approx(1060.1)]
    assert item.summary()["malloc_trims"] == 1
    assert item.__name__ == "malloc_trim"
