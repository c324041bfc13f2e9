"""Real-time scheduling of a thread: SCHED_FIFO and CPU affinity, or a clear refusal."""

from __future__ import annotations

import os
import threading

from valter.realtime import RealtimeError, apply, describe


def _in_a_thread(fn):
    """Run ``fn`` in a fresh thread (the settings are per thread) and return its result
    or the exception it raised."""
    out: list = []

    def target():
        try:
            out.append(fn())
        except Exception as exc:
            out.append(exc)

    t = threading.Thread(target=target)
    t.start()
    t.join()
    return out[0]


def test_nothing_asked_is_normal_scheduling():
    assert _in_a_thread(lambda: apply(0, ())) == "normal scheduling"


def test_cpu_affinity_applies_to_the_calling_thread_only():
    cpu = min(os.sched_getaffinity(0))
    before = os.sched_getaffinity(0)
    result = _in_a_thread(lambda: (apply(0, (cpu,)), os.sched_getaffinity(0)))
    assert result == (f"CPUs {cpu}", {cpu})
    assert os.sched_getaffinity(0) == before


def test_an_unavailable_cpu_is_refused_naming_the_allowed_ones():
    err = _in_a_thread(lambda: apply(0, (4095,)))
    assert isinstance(err, RealtimeError)
    assert "CPU 4095 is not available" in str(err) and "allowed" in str(err)


def test_a_priority_above_the_maximum_is_refused():
    err = _in_a_thread(lambda: apply(100, ()))
    assert isinstance(err, RealtimeError) and "allowed: 1..99" in str(err)


def test_sched_fifo_is_set_or_refused_with_how_to_allow_it():
    result = _in_a_thread(lambda: (apply(10, ()), describe()))
    if isinstance(result, RealtimeError):
        assert "CAP_SYS_NICE" in str(result) and "realtime_priority = 0" in str(result)
    else:
        done, now = result
        assert done == "SCHED_FIFO priority 10" and now.startswith("SCHED_FIFO 10 ")
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this thread is unchanged


def test_describe_names_policy_priority_and_cpus():
    cpus = ",".join(map(str, sorted(os.sched_getaffinity(0))))
    assert describe() == f"SCHED_OTHER 0 on CPUs {cpus}"
