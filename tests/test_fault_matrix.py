"""The fast rows of the fault matrix (bench/faults.py; ``make faults`` runs every row).

Each row runs the full loop (emulator, ultrasound plugin, gateway, recording) in lockstep
and injects one fault; the row passes when the gateway kept every cap, the recording is
readable by the mcap library's plain reader, and the fault had the documented effect
(docs/reliability.md).
"""

from __future__ import annotations

import socket
import time

import pytest

from bench.faults import matrix, run_fault
from bench.loop_harness import Loop
from bench.loop_run import LoopSpec

FAST = [f for f in matrix() if f.fast]


@pytest.mark.parametrize("fault", FAST, ids=[f.name for f in FAST])
def test_fault_row_passes(fault, tmp_path):
    row = run_fault(fault, tmp_path)
    print(f"\n{row.fault}: {row.gateway_did}; recovery {row.recover_cycles} cycles")
    assert row.passed, row.why
    assert not row.cap_exceeded and row.recording_complete


def test_a_gateway_that_cannot_start_fails_the_run_at_once_with_its_reason(tmp_path):
    """A gateway that exits with an error leaves the controller unanswered: the harness
    stops waiting for the program then, not at the spec's time-out, and the run says why
    the gateway exited (the last line of its log), so a failed row in CI names the cause."""
    loop = Loop(LoopSpec(timeout_s=100.0), tmp_path, name="taken")
    with socket.socket() as holder:  # the gateway's Zenoh listener port, taken
        holder.bind(("127.0.0.1", loop.ports["gateway"]))
        holder.listen()
        t0 = time.monotonic()
        with loop:
            run = loop.finish()
    problem = run.exit_problem("gateway")
    assert problem is not None and problem.startswith("gateway exited 1: ")
    assert "Address already in use" in problem, problem
    assert time.monotonic() - t0 < 40, "the harness waited for a controller nobody answers"
