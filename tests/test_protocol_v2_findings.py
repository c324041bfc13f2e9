"""Regression tests for the measured findings of issue 9, each failing on val2-alter/1's
implementation: a controller and an always-on-time host on a paced line (TIM-1) must see
no miss at start-up at any rate, none when ALTOFF is directly followed by ALTON, no
spurious REP after a lone LOCATION_REPORT, and no NOT_ACTIVE for a reply in flight after a
time-out (spec SES-12, TIM-6, TIM-8, LNK-14, CYC-7)."""

from __future__ import annotations

import pytest

from tests.alter_locations import LOCATIONS
from tests.paced_pair import PacedPair
from valter import protocol

ONE = ".PROGRAM t()\n    SPEED 20 ALWAYS\n    ALTON 3\n    MOVES b\n    ALTOFF\n.END\n" + LOCATIONS
BACK_TO_BACK = (
    ".PROGRAM t()\n    SPEED 50 ALWAYS\n"
    + "    ALTON 3\n    MOVES b\n    ALTOFF\n    ALTON 3\n    MOVES a\n    ALTOFF\n" * 3
    + ".END\n"
    + LOCATIONS
)
IDLE = ".PROGRAM t()\n    DELAY 2\n.END\n" + LOCATIONS


def missed(pair: PacedPair) -> list[int]:
    return [
        r.cycle for r in pair.of(protocol.CycleRequest) if r.status & protocol.Status.REPLY_MISSED
    ]


@pytest.mark.parametrize("baud", [9600, 19200, 38400])
def test_a_session_starts_and_runs_without_a_miss_at_every_rate(baud: int) -> None:
    pair = PacedPair(ONE, baud)
    pair.run(60)
    assert (
        pair.of(protocol.AlterStart)
        and pair.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.PROGRAM
    )
    assert missed(pair) == [] and pair.session.counters.misses == 0
    assert not pair.of(protocol.Error)  # 9600 baud v1: REPLY_TIMEOUT within five cycles
    # every request answered on time, but the last L - 1 replies, in flight at the end
    counters = pair.session.counters
    lead = pair.of(protocol.AlterStart)[0].reply_lead
    assert counters.replies + counters.late == len(pair.of(protocol.CycleRequest))
    assert (
        counters.late == lead - 1 == len([e for e in pair.events("late_reply") if e["in_flight"]])
    )


@pytest.mark.parametrize("baud", [9600, 19200, 38400])
def test_altoff_directly_followed_by_alton_six_sessions_without_a_miss(baud: int) -> None:
    from valter.protocol.timing import altoff_alton_handover, budget

    pair = PacedPair(BACK_TO_BACK, baud)
    pair.run(400)
    ends = pair.of(protocol.AlterEnd)
    assert (
        len(pair.of(protocol.AlterStart)) == 6
        and [e.reason for e in ends] == [protocol.EndReason.PROGRAM] * 6
    )
    assert missed(pair) == [] and not pair.of(protocol.Error)
    # outside finding 6: at 9600 (L = 2) the last reply's ACK waits behind the burst and the
    # host's REP fires once per handover, as TIM-8's table says; none at 19200 and 38400
    fires = altoff_alton_handover(budget(baud)).rep_fires
    assert pair.host.counters.reps_sent == (5 if fires else 0)
    assert pair.session.link.counters.reps_sent == 0


@pytest.mark.parametrize("baud", [9600, 19200, 38400])
def test_no_spurious_rep_around_location_reports(baud: int) -> None:
    pair = PacedPair(IDLE, baud)
    pair.run(5)
    pair.host_send(protocol.LocationQuery())
    pair.run(20)
    assert pair.of(protocol.LocationReport)  # the answer to the query
    assert pair.session.link.counters.reps_sent == 0
    assert pair.host.counters.reps_sent == 0
    start = PacedPair(ONE, baud)  # ALTER_START + LOCATION_REPORT back to back
    start.run(60)
    assert start.session.link.counters.reps_sent == 0 and start.host.counters.reps_sent == 0


def test_replies_in_flight_after_a_time_out_draw_no_not_active() -> None:
    # a host that answers every request 30 ms after it arrived: every reply is late at 9600
    pair = PacedPair(ONE, 9600, host_s=0.030, timeout_cycles=3)
    pair.run(40)
    codes = [e.code for e in pair.of(protocol.Error)]
    assert codes == [protocol.ErrorCode.REPLY_TIMEOUT]  # v1 added NOT_ACTIVE for a reply in flight
    assert pair.session.counters.not_active == 0
    late = pair.events("late_reply")
    assert any(e["in_flight"] for e in late)


@pytest.mark.parametrize("how", ["corrupt", "drop"])
@pytest.mark.parametrize("baud", [9600, 19200, 38400])
def test_one_broken_request_is_recovered_inside_the_default_time_out(baud: int, how: str):
    from valter.protocol.timing import budget

    pair = PacedPair(ONE, baud)
    pair.run(1)  # ALTON: ALTER_START is on the line
    first = pair.session.alter.first
    pair.break_request(first + 5, how)
    pair.run(60)
    assert not pair.of(protocol.Error), pair.of(protocol.Error)  # TIM-9: no REPLY_TIMEOUT
    assert pair.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.PROGRAM
    link = pair.session.link.counters
    assert (link.naks_received if how == "corrupt" else link.reps_sent) >= 1
    tolerance = pair.of(protocol.AlterStart)[0].timeout_cycles
    assert tolerance == budget(baud).default_timeout_cycles
    assert pair.session.counters.misses <= tolerance


@pytest.mark.parametrize("baud", [9600, 19200, 38400])
def test_a_paced_host_answering_just_inside_the_deadline_is_never_late(baud: int) -> None:
    # outside finding 2: a host answering at D - 1 ms, its bytes paced (PHY-4) and read one
    # by one, was judged late every cycle (REPLY_TIMEOUT) because the controller's line
    # model charged the wire time again after reading each byte (TIM-4, TIM-10, SES-12)
    from valter.protocol.timing import budget

    deadline = budget(baud).host_deadline_s
    pair = PacedPair(ONE, baud, host_s=deadline - 0.001, paced_host=True)
    pair.run(60)
    assert pair.of(protocol.AlterEnd)[-1].reason is protocol.EndReason.PROGRAM
    assert missed(pair) == [] and not pair.of(protocol.Error)
    late = [e for e in pair.events("late_reply") if not e["in_flight"]]
    assert late == [] and pair.session.counters.replies >= 15


def _longest_run(cycles: list[int]) -> int:
    best = run = 0
    for i, cycle in enumerate(cycles):
        run = run + 1 if i and cycle == cycles[i - 1] + 1 else 1
        best = max(best, run)
    return best


@pytest.mark.parametrize("at_deadline", [False, True])
@pytest.mark.parametrize("baud", [9600, 19200, 38400])
def test_one_nak_costs_the_consecutive_misses_of_the_tim9_table(baud: int, at_deadline: bool):
    # outside finding 7: TIM-9's table counts the consecutive misses of one NAK recovery;
    # a paced host answering at once or at D must see exactly that run
    from valter.protocol.timing import budget, nak_recovery

    b = budget(baud)
    host_s = b.host_deadline_s if at_deadline else 0.0
    pair = PacedPair(ONE, baud, host_s=host_s, paced_host=True)
    pair.run(1)
    pair.break_request(pair.session.alter.first + 5, "corrupt")
    pair.run(60)
    assert pair.session.link.counters.naks_received == 1 and not pair.of(protocol.Error)
    assert _longest_run(missed(pair)) == nak_recovery(b, host_s=host_s).misses


def test_a_time_out_during_link_recovery_does_not_blame_the_version() -> None:
    # outside finding 8: the replies of a v2 host held up behind a NAK recovery (none had
    # arrived at the time-out) drew "does the host speak val2-alter/2?" (VER-5)
    pair = PacedPair(ONE, 9600, timeout_cycles=1)  # times out before any reply arrives
    pair.run(1)
    pair.break_request(pair.session.alter.first, "corrupt")  # costs 6 misses at 9600
    pair.run(40)
    assert [e.code for e in pair.of(protocol.Error)] == [protocol.ErrorCode.REPLY_TIMEOUT]
    end = next(e for e in pair.events("alter_end") if e["reason"] == "ERROR")
    assert end["replies"] == 0 and "held up" in end["hint"]
    assert "speak" not in end["hint"]
    assert any(e["in_flight"] for e in pair.events("late_reply"))  # they came, too late
