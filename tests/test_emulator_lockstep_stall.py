"""Lockstep is deterministic even when the emulator's own process stalls (docs/emulator.md,
"Lockstep"; spec CYC-10, TIM-10).

While the emulator is stopped its virtual clock stands still, but the host's DDCMP timers
run on the wall clock: a reply left unacknowledged for the REP time (56 ms at 19200 baud)
draws REPs; they reach the emulator in a pile in front of the next reply, and its ACKs
answering them go out in front of the next request. In lockstep only data messages take
line time (TIM-10), so those control frames cannot make a reply late in virtual time; a
paused machine must not turn into misses in a lockstep run. (Before that rule, this test
saw 8 and 9 late replies of 40 in two runs, and the multi-arm router test failed on one in
CI; with the host's control frames uncharged but the emulator's ACKs still on its line, it
failed in 5 of 8 runs beside two busy processes.)
"""

from __future__ import annotations

import signal
import threading
import time

from tests.test_emulator_process_startup import Emulator, Host, write_program
from valter import protocol

PAUSE_S = 0.25  # over four times the host's REP time at 19200 baud (56 ms)
RUN_S = 0.005  # then the emulator runs this long before the next pause


def test_a_stopped_emulator_in_lockstep_misses_no_reply(tmp_path):
    emulator = Emulator(
        "--no-truth", "--clock", "lockstep", "--program", str(write_program(tmp_path, 3, speed=10)),
        "--execute", "t", "--exit-when-done",
    )  # fmt: skip
    stop = threading.Event()
    pauses = [0]

    def pause_repeatedly() -> None:
        while not stop.wait(RUN_S):
            emulator.proc.send_signal(signal.SIGSTOP)
            time.sleep(PAUSE_S)
            emulator.proc.send_signal(signal.SIGCONT)
            pauses[0] += 1

    pauser = threading.Thread(target=pause_repeatedly, daemon=True)
    try:
        host = Host(emulator.info["serial"])
        host.run_until(lambda: host.of(protocol.AlterStart), 30)
        pauser.start()
        host.run_until(lambda: emulator.proc.poll() is not None, 120)
        stop.set()
        pauser.join(5)
        for _ in range(5):
            host.pump(0.01)
        assert emulator.wait() == 0
    finally:
        stop.set()
        if emulator.proc.poll() is None:
            emulator.proc.send_signal(signal.SIGCONT)
        emulator.stop()
    summary = emulator.named("summary")[-1]
    link = summary["link"]
    # the stalls did what a paused machine does: the host repeated itself meanwhile
    assert pauses[0] >= 10
    assert host.link.counters.reps_sent >= 3, host.link.counters
    assert link["frames_received"] - link["messages_received"] >= 3, link
    session = summary["session"]
    assert session["requests"] >= 30
    late = emulator.named("late_reply")
    assert (session["misses"], session["late"]) == (0, 0), (session, late)
    requests = host.of(protocol.CycleRequest)
    assert not any(r.status & protocol.Status.REPLY_MISSED for r in requests)
