"""When the gateway expects the next request (gateway/next_request.py): on the controller's
cycle grid as its earliest reads show it; a late read does not move the grid, an early one
does, a slow drift is followed, a read far off the grid starts it anew."""

from __future__ import annotations

from gateway.next_request import DRIFT_PER_CYCLE_NS, QUIET_BEFORE_REQUEST_NS, NextRequest

T_US = 28_000
T = T_US * 1000


def _after(reads: list[int]) -> NextRequest:
    nr = NextRequest()
    for r in reads:
        nr.replied(r, T_US)
    return nr


def test_a_late_read_does_not_move_the_grid() -> None:
    nr = _after([0, T, 2 * T + 3_000_000])  # the third read 3 ms late (a stall, a late wake)
    assert nr.due_ns == 3 * T + DRIFT_PER_CYCLE_NS
    assert nr.cutoff_ns() == nr.due_ns - QUIET_BEFORE_REQUEST_NS


def test_an_early_read_moves_the_grid_at_once() -> None:
    nr = _after([0, T - 1_500_000])  # the first read was late: the grid is earlier
    assert nr.due_ns == 2 * T - 1_500_000


def test_a_controller_clock_slower_than_the_hosts_is_followed() -> None:
    drift = 5_000  # ns per cycle, 180 ppm
    nr = _after([k * (T + drift) for k in range(200)])
    assert nr.due_ns == 199 * (T + drift) + T  # each read on time: the grid moved with it


def test_a_read_far_off_the_grid_starts_it_anew() -> None:
    nr = _after([0, T, 2 * T + 100_000_000])  # a 100 ms pause
    assert nr.due_ns == 3 * T + 100_000_000
    nr.reset()
    assert nr.due_ns == 0 and nr.cutoff_ns() == 0 and not nr.due_soon(0)


def test_lockstep_keeps_no_grid() -> None:
    nr = NextRequest(wall_clock=False)
    nr.replied(5, T_US)
    assert nr.due_ns == 0 and nr.cutoff_ns() == 0


def test_the_quiet_window_is_at_most_a_quarter_before_and_an_eighth_after() -> None:
    """2.5 ms before the due time and 1 ms after at 28 ms cycles; at 4 ms, 1 ms and 0.5 ms
    (so that the slack still has most of the cycle for the samples)."""
    for cycle_us, before_ns, after_ns in ((28_000, 2_500_000, 1_000_000),
                                          (4_000, 1_000_000, 500_000)):  # fmt: skip
        nr = NextRequest()
        nr.replied(0, cycle_us)
        due = cycle_us * 1000
        assert nr.cutoff_ns() == due - before_ns
        inside = [due - before_ns, due, due + after_ns]
        outside = [due - before_ns - 1, due + after_ns + 1]
        assert all(nr.due_soon(t) for t in inside)
        assert not any(nr.due_soon(t) for t in outside)
