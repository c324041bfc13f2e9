"""The lockstep wait (gateway/intake.py LockstepWait): requests that wait for their tagged
samples are answered once each, in the order they came (CYC-9), each after at most its
own wait; a request that comes while another waits queues behind it."""

from __future__ import annotations

from gateway.intake import LockstepWait
from valter.protocol import CycleRequest


class Timers:
    """call_later on a hand-driven clock."""

    def __init__(self) -> None:
        self.now = 0.0
        self.due: list[list] = []  # [time, callback, cancelled]

    def call_later(self, delay: float, callback):
        entry = [self.now + delay, callback, False]
        self.due.append(entry)

        class Handle:
            def cancel(self) -> None:
                entry[2] = True

        return Handle()

    def advance(self, to: float) -> None:
        while True:
            ready = sorted((e for e in self.due if e[0] <= to and not e[2]), key=lambda e: e[0])
            if not ready:
                break
            entry = ready[0]
            self.due.remove(entry)
            self.now = entry[0]
            entry[1]()
        self.now = to


class Gate:
    def __init__(self) -> None:
        self.samples: dict[int, str] = {}
        self.refused: dict[int, str] = {}
        self.rejected: list[str] = []

    def for_cycle(self, cycle: int):
        return self.samples.get(cycle)

    def refused_for(self, cycle: int):
        return self.refused.get(cycle)

    def reject(self, key: str, reason: str, text: str) -> None:
        self.rejected.append(reason)


class Intake:
    def __init__(self) -> None:
        self.gate = Gate()

    def drain(self) -> None:
        pass


def _wait(timers: Timers, intake: Intake, answered: list) -> LockstepWait:
    def answer(request, read_ns, m, extra):
        answered.append((request.cycle, m, extra))

    return LockstepWait(intake, lambda: None, timers.call_later, answer, 0.5, 0.01)


def test_a_request_arriving_while_another_waits_is_answered_after_it_in_order() -> None:
    timers, intake, answered = Timers(), Intake(), []
    wait = _wait(timers, intake, answered)
    wait.offer(CycleRequest(10), 1)
    timers.advance(0.1)
    intake.gate.samples[11] = "s11"  # the next request's sample is already there
    wait.offer(CycleRequest(11), 2)
    assert answered == [] and wait.pending == 2  # 11 must not overtake 10
    intake.gate.samples[10] = "s10"
    timers.advance(0.12)
    assert answered == [(10, "s10", ()), (11, "s11", ())]
    timers.advance(5.0)
    assert len(answered) == 2  # no timer answers anything twice


def test_each_waiting_request_gets_its_own_full_wait() -> None:
    timers, intake, answered = Timers(), Intake(), []
    wait = _wait(timers, intake, answered)
    wait.offer(CycleRequest(10), 1)
    timers.advance(0.3)
    wait.offer(CycleRequest(11), 2)
    timers.advance(0.5)  # 10's wait is over, 11's is not
    assert answered == [(10, None, ("lockstep_timeout",))]
    timers.advance(0.79)
    assert len(answered) == 1
    timers.advance(0.81)
    assert answered[1] == (11, None, ("lockstep_timeout",))
    assert intake.gate.rejected == ["stale", "stale"]


def test_nothing_waits_when_the_sample_is_there() -> None:
    timers, intake, answered = Timers(), Intake(), []
    wait = _wait(timers, intake, answered)
    intake.gate.samples[7] = "s7"
    wait.offer(CycleRequest(7), 1)
    assert answered == [(7, "s7", ())] and wait.pending == 0
    wait.cancel()
    timers.advance(5.0)
    assert len(answered) == 1


def test_a_refused_sample_ends_the_wait_at_once() -> None:
    """The probe published no echo for the cycle: nothing to wait for (a dropout cost the
    whole wait, 500 ms, before)."""
    timers, intake, answered = Timers(), Intake(), []
    wait = _wait(timers, intake, answered)
    wait.offer(CycleRequest(12), 1)
    intake.gate.refused[12] = "no_echo"
    timers.advance(0.02)
    assert answered == [(12, None, ("sample_no_echo",))]
    assert intake.gate.rejected == []  # the gate counted it already, not as stale


def test_a_sample_that_comes_answers_its_waiting_request_before_the_next_poll() -> None:
    """Zenoh's thread hands each lockstep sample's arrival to the loop (poke): the request
    that waited for it is answered then, not at the next poll (5 ms later at most)."""
    timers, intake, answered = Timers(), Intake(), []
    wait = _wait(timers, intake, answered)
    wait.offer(CycleRequest(20), 1)
    timers.advance(0.003)
    wait.poke()  # a sample of another cycle came: nothing to answer yet
    assert answered == [] and wait.pending == 1
    intake.gate.samples[20] = "s20"
    wait.poke()
    assert answered == [(20, "s20", ())] and wait.pending == 0
    wait.poke()  # nothing waits: a late wake answers nothing twice
    timers.advance(5.0)
    assert len(answered) == 1
