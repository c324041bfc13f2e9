"""The timing model (spec section 8): the generated tables, and the rules checked from the
spec's formulas by hand, as an outside implementer would."""

from __future__ import annotations

from pathlib import Path

import pytest

from valter.protocol import Link, link_up, timing_tables
from valter.protocol.arrivals import LockstepArrivals, ReceiveTimes
from valter.protocol.ddcmp import rep
from valter.protocol.timing import (
    BAUD_RATES,
    CONTROLLER_GUARD_S,
    HOST_MARGIN_S,
    LineModel,
    budget,
    check_fits,
    first_request_cycle,
    nak_recovery,
)

SPEC = Path(__file__).resolve().parent.parent / "protocols" / "val2-alter.md"


def test_spec_tables_are_the_generated_ones() -> None:
    text = timing_tables.spec_section(SPEC.read_text())
    assert text == timing_tables.render().strip("\n"), (
        "protocols/val2-alter.md section 8 drifted from valter.protocol.timing; paste the "
        "output of `python -m valter.protocol.timing_tables` between the markers"
    )


@pytest.mark.parametrize("baud", BAUD_RATES)
def test_wire_times_are_ten_bits_per_byte(baud: int) -> None:
    b = budget(baud)
    assert b.request_wire_s == pytest.approx(19 * 10 / baud)  # TIM-2: 9 + 10 bytes
    assert b.reply_wire_s == pytest.approx(21 * 10 / baud)  # 11 + 10 bytes
    assert b.wire_s("ALTER_START") == pytest.approx(28 * 10 / baud)  # 18-byte v2 payload


@pytest.mark.parametrize("baud", BAUD_RATES)
def test_rep_timeout_exceeds_a_location_report_ack_delay_and_an_ack(baud: int) -> None:
    b = budget(baud)
    tb = 10 / baud
    assert b.rep_timeout_s > b.ack_delay_s + 62 * tb + 8 * tb  # TIM-8
    assert b.ack_delay_s > b.host_deadline_s  # TIM-7


@pytest.mark.parametrize("baud", BAUD_RATES)
def test_first_request_only_after_start_up_and_the_hosts_ack_cleared(baud: int) -> None:
    b = budget(baud)
    tb = 10 / baud
    offset = b.first_cycle_offset(28 + 62)
    clear = 90 * tb + 0.020 + 8 * tb  # TIM-6 by hand
    assert offset * 0.028 >= clear > (offset - 1) * 0.028


def test_9600_start_up_takes_five_cycles_and_fits_with_twenty_percent_margin() -> None:
    b = budget(9600)
    assert b.first_cycle_offset(90) == 5
    assert b.reply_lead == 2 and b.fits
    assert 1 - b.occupancy_to_controller >= 0.2


def test_six_joints_at_9600_are_refused_naming_rate_and_joints() -> None:
    with pytest.raises(ValueError, match=r"9600 baud.*6 feedback joints.*TIM-5"):
        check_fits(budget(9600, feedback_joints=6))


@pytest.mark.parametrize("baud", BAUD_RATES)
def test_default_timeout_survives_one_nak_and_one_loss(baud: int) -> None:
    b = budget(baud)
    assert b.default_timeout_cycles >= 3
    assert nak_recovery(b).misses <= b.default_timeout_cycles  # TIM-9
    assert nak_recovery(b, lost=True).misses <= b.default_timeout_cycles


def test_line_queues_frames_in_order_at_line_speed() -> None:
    line = LineModel(9600)
    assert line.send(19, 0.0) == pytest.approx(19 * 10 / 9600)
    # queued while busy: starts when the first has left
    assert line.send(8, 0.001) == pytest.approx(27 * 10 / 9600)
    assert line.send(8, 1.0) == pytest.approx(1.0 + 8 * 10 / 9600)


def test_received_bytes_are_not_charged_the_wire_time_twice() -> None:
    # TIM-10 / PHY-4: a byte is handed over once it has crossed; a chunk of k bytes read
    # at t ends at max(t, previous end + tb) + (k - 1) tb
    tb = 10 / 9600
    rx = ReceiveTimes(9600)
    rx.feed(21, now=1.0)  # an unpaced writer's frame read at once: stretched to line speed
    assert rx.arrival(21) == pytest.approx(1.0 + 20 * tb)
    rx.feed(8, now=1.0)  # read together: behind the first 21 bytes
    assert rx.arrival(29) == pytest.approx(1.0 + 28 * tb)
    paced = ReceiveTimes(9600)  # a paced writer's bytes read as they come: when read
    for i in range(21):
        paced.feed(1, now=3.0 + (i + 1) * tb)
    assert paced.arrival(21) == pytest.approx(3.0 + 21 * tb)


def test_in_lockstep_only_data_messages_take_line_time() -> None:
    # TIM-10, lockstep: a data message of p payload bytes read at virtual time t ends at
    # max(t, e + tb, s + tb) + (p + 10 - 1) tb; control frames are not charged at all
    tb = 10 / 19200
    rx = LockstepArrivals(19200)
    s = 1.0099  # the last byte of our latest request reaches the host
    assert rx.arrival(11, now=1.0, not_before=s) == pytest.approx(s + 21 * tb)
    # the next reply, read at the same frozen virtual time, queues behind the first
    assert rx.arrival(11, now=1.0, not_before=s) == pytest.approx(s + 42 * tb)
    # a later request: its reply starts after it, whatever came before
    assert rx.arrival(11, now=1.028, not_before=1.0379) == pytest.approx(1.0379 + 21 * tb)


def test_in_lockstep_the_controllers_control_frames_hold_no_line_time() -> None:
    # TIM-10, lockstep: control frames take no line time in either direction, so the ACK
    # a host's REP draws does not hold back the next request; a data message does
    tb = 10 / 19200
    ctl, host = Link(baud=19200, control_on_line=False), Link(baud=19200)
    link_up(ctl, host)
    ctl.data_to_send()
    ctl.send(bytes(9), 1.0)  # a 19-byte CYCLE_REQUEST frame
    assert ctl.line.free_at == ctl.data_cleared == pytest.approx(1.0 + 19 * tb)
    host.receive(ctl.data_to_send(), 1.0)
    ctl.receive(rep(0).encode() * 3, 1.001)  # three REPs: each answered
    assert ctl.data_to_send()
    assert ctl.line.free_at == pytest.approx(1.0 + 19 * tb)
    ctl.send(bytes(9), 1.028)
    assert ctl.data_cleared == pytest.approx(1.028 + 19 * tb)
    charged = Link(baud=19200)  # a wall-clock controller: the ACKs hold the line
    link_up(charged, Link(baud=19200))
    charged.data_to_send()
    charged.receive(rep(0).encode() * 3, 1.0)
    assert charged.line.free_at == pytest.approx(1.0 + 24 * tb)


def test_a_host_meeting_the_deadline_has_the_stated_margin() -> None:  # TIM-4
    for baud in BAUD_RATES:
        b = budget(baud)
        reply_end = b.request_wire_s + b.host_deadline_s + b.reply_wire_s
        slack = b.reply_lead * b.cycle_s - CONTROLLER_GUARD_S - reply_end
        assert HOST_MARGIN_S <= slack < HOST_MARGIN_S + 1e-5
        assert round(b.host_deadline_s * 1e3, 2) == pytest.approx(b.host_deadline_s * 1e3)


def test_first_request_cycle_counts_what_is_still_on_the_line() -> None:
    b = budget(19200)
    line = LineModel(19200)
    assert first_request_cycle(line, 0.0, 0.0, 10, 0.028, b.ack_delay_s) == 13  # TIM-6 table
    line.send(14 + 62, 0.0)  # ALTER_END + LOCATION_REPORT of the session just ended
    assert first_request_cycle(line, 0.0, 0.0, 10, 0.028, b.ack_delay_s) == 14


def test_every_margin_of_the_scenario_tables_is_non_negative() -> None:  # TIM-11
    tables = [
        timing_tables.startup_table(),
        timing_tables.altoff_alton_table(),
        timing_tables.handover_table(),
        timing_tables.after_timeout_table(),
        timing_tables.recovery_table(),
        timing_tables.shutdown_table(),
        timing_tables.steady_table(),
    ]
    checked = 0
    for table in tables:
        head = [c.strip() for c in table[0].strip("|").split("|")]
        columns = [i for i, name in enumerate(head) if name.startswith("margin")]
        for row in table[2:]:
            cells = [c.strip() for c in row.strip("|").split("|")]
            for i in columns:
                assert float(cells[i].rstrip(" %")) >= 0, (head[i], row)
                checked += 1
    assert checked == 21
