"""The floor a pty puts under any host's response time: two processes and nothing else.

One process writes a 19-byte "request" to a pty every cycle and waits for the first byte
of a 21-byte "reply", which the other process (on the pty's other side) writes as soon as
the 19 bytes are in. Both run with the priorities the controller-view benchmark gives the
controller and the gateway (SCHED_FIFO when allowed). What it measures is the kernel's
pty hand-over (the tty flip-buffer work that runs in a kernel worker thread) and two
wake-ups: time a gateway cannot see and cannot shorten on a pty. A real serial port has
its own driver path; this is the figure for the emulator's and the suite's ptys.

``--busy-after-ms MS`` makes the answering side keep its CPU that long after each reply
(a spin, as a gateway's after-reply work does): with SCHED_FIFO, whether the reply's bytes
still reach the requester at once shows whether the kernel's pty work waits for that CPU;
``--idle-after-ms MS`` sleeps that long between the reply and the spin (the gateway's
fix: valter-gateway leaves its CPU free for a moment after each reply).

``python -m bench.pty_floor [--seconds S] [--cycle-ms MS] [--priority P] [--busy-after-ms
MS] [--idle-after-ms MS]`` prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import pty
import select
import sys
import time
import tty

import numpy as np

REQUEST_BYTES, REPLY_BYTES = 19, 21


def _set_fifo(priority: int) -> None:
    if priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))


def _answer(fd: int, priority: int, busy_s: float, idle_s: float) -> None:
    """The child: a reply as soon as each request's bytes are in, then ``idle_s`` asleep
    and ``busy_s`` of spin (never returns)."""
    _set_fifo(priority)
    pending = 0
    while True:
        data = os.read(fd, 256)
        if not data:
            os._exit(0)
        pending += len(data)
        while pending >= REQUEST_BYTES:
            pending -= REQUEST_BYTES
            os.write(fd, b"R" * REPLY_BYTES)
            if idle_s:
                time.sleep(idle_s)
            end = time.monotonic() + busy_s
            while time.monotonic() < end:
                pass


def round_trips(
    seconds: float, cycle_s: float, priority: int, busy_after_s: float = 0.0,
    idle_after_s: float = 0.0,
) -> dict[str, float | int]:  # fmt: skip
    """Request written -> the reply's first byte read, in ms: p50, p99, p99.9, max, count.
    ``priority``: SCHED_FIFO of the answering side (the requester one above); 0: none.
    ``busy_after_s``: the answering side's spin after each reply, after ``idle_after_s``
    asleep (s)."""
    master, slave = pty.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    child = os.fork()
    if child == 0:  # pragma: no cover (the child process)
        os.close(master)
        _answer(slave, priority, busy_after_s, idle_after_s)
    os.close(slave)
    old = os.sched_getscheduler(0), os.sched_getparam(0)
    times: list[float] = []
    try:
        _set_fifo(priority + 1 if priority else 0)
        due = time.monotonic()
        for _ in range(max(1, round(seconds / cycle_s))):
            due += cycle_s
            while (left := due - time.monotonic()) > 0:
                time.sleep(left)
            t0 = time.monotonic()
            os.write(master, b"Q" * REQUEST_BYTES)
            if not select.select([master], [], [], 1.0)[0]:
                continue
            times.append(time.monotonic() - t0)
            need = REPLY_BYTES
            while need > 0:
                need -= len(os.read(master, 256))
    finally:
        if priority:
            os.sched_setscheduler(0, old[0], old[1])
        os.kill(child, 9)
        os.waitpid(child, 0)
        os.close(master)
    ms = np.asarray(times) * 1e3
    return {
        "count": int(ms.size),
        "p50_ms": float(np.percentile(ms, 50)),
        "p99_ms": float(np.percentile(ms, 99)),
        "p999_ms": float(np.percentile(ms, 99.9)),
        "max_ms": float(ms.max()),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.pty_floor", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--seconds", type=float, default=30.0, help="length of the run (s)")
    p.add_argument("--cycle-ms", type=float, default=28.0, help="request period (ms)")
    p.add_argument("--priority", type=int, default=0, help="SCHED_FIFO of the answering side")
    p.add_argument(
        "--busy-after-ms", type=float, default=0.0, help="answering side's spin after a reply"
    )
    p.add_argument(
        "--idle-after-ms", type=float, default=0.0, help="answering side's sleep before the spin"
    )
    args = p.parse_args(argv)
    figures = round_trips(
        args.seconds, args.cycle_ms / 1e3, args.priority, args.busy_after_ms / 1e3,
        args.idle_after_ms / 1e3,
    )  # fmt: skip
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
