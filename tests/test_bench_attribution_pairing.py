"""The controller-view benchmark pairs the gateway's timing log with the controller's
cycles by cycle number; both carry the 16-bit wire number, which wraps every 65,536 cycles
(4 min 22 s at 4 ms): the pairing must follow the count, not the wire number."""

from __future__ import annotations

from bench.bench_controller_view import unwrapped


def test_wire_cycle_numbers_are_counted_across_the_wrap() -> None:
    wire = [(65530 + k) & 0xFFFF for k in range(12)]
    assert list(unwrapped(wire)) == [65530 + k for k in range(12)]
    twice = [k & 0xFFFF for k in range(0, 150_000, 7)]
    assert list(unwrapped(twice)) == list(range(0, 150_000, 7))
    assert list(unwrapped([])) == []
