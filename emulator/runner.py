"""The emulator's runtime: the cycle loop of one controller, its ports and its clock.

One thread; :func:`select.select` on the serial port, the terminal and a signal wake-up
pipe. It talks to the wire only through the controller-side session
(:class:`emulator.session.ControllerSession`: bytes in, cycles, bytes out, link timers,
lockstep readiness) and to the line only through :class:`emulator.serial_side.SerialSide`.

- Wall clock: cycle k runs once its absolute deadline ``t0 + k * 28 ms`` has passed; the
  lateness of every cycle is measured, and after a pause of the process longer than a
  cycle the schedule is re-anchored (a real controller never stops).
- Lockstep: virtual time, cycle * 28 ms. While a program runs, the next cycle runs as
  soon as the session says it may (the due reply has arrived; without ALTER, everything
  sent is acknowledged), or after ``lockstep_grace`` wall seconds. While none runs, time
  stands still except that a pending link timer fires after the grace time without input.

Ends on SIGINT/SIGTERM (the arm stopped, ALTER ended with ABORT, the link flushed for up to
1 s: exit 0), at the end of the program with ``exit_when_done``, on a port failure (exit 1)
or when the JSON events can no longer be written to stdout (a clean stop, exit 1).
"""

from __future__ import annotations

import select
import signal
import sys
import time

from emulator.clock import Lateness, LockstepClock, WallClock
from emulator.controller import Controller
from emulator.events_out import EventOutput
from emulator.options import EmulatorOptions
from emulator.ports import PortError
from emulator.request_timing import RequestTiming
from emulator.serial_side import SerialSide
from emulator.session import ControllerSession
from emulator.terminal import Terminal
from emulator.truth import TruthPublisher
from valter.entry import EXIT_FAILURE, EXIT_OK, SignalStop
from valter.protocol import ErrorCode

FLUSH_TIMEOUT_S = 5.0
POLL_S = 0.001  # ports without a descriptor are polled this often
SPIN_S = 0.002  # lockstep: poll for the host's reply this long before sleeping in select


class Emulator:
    """The cycle loop (see the module docstring); :func:`emulator.setup.build` makes one."""

    def __init__(
        self,
        options: EmulatorOptions,
        *,
        controller: Controller,
        session: ControllerSession,
        serial: SerialSide,
        terminal: Terminal,
        truth: TruthPublisher | None,
    ) -> None:
        self.options = options
        self.controller = controller
        self.session = session
        self.serial = serial
        self.terminal = terminal
        self.truth = truth
        self.out = EventOutput(options.json_events)
        self.clock = LockstepClock(controller.cycle_s) if options.lockstep else None
        self.wall = WallClock(controller.cycle_s)
        self.lateness = Lateness(controller.cycle_s)
        self.request_timing = RequestTiming(serial, controller.cycle_s)
        self.flushed = True  # False if exit_when_done gave up waiting for the host
        self._wakeup = SignalStop()
        self._done: tuple[int, float] | None = None  # exit code and flush deadline
        self._was_running = False
        self._gave_up: tuple[int, int, bool] | None = None
        self._spin_ok = True
        self._idle_moved = time.monotonic()  # lockstep: when idle virtual time last moved

    def now(self) -> float:
        """Seconds on the session's clock: virtual in lockstep, monotonic in wall mode."""
        return self.clock.now() if self.clock is not None else time.monotonic()

    # --- start and stop ------------------------------------------------------------------

    def run(self) -> int:
        """Run to the end (module docstring); the exit code. Closes what it opened."""
        self._wakeup.install()
        try:
            # STRT goes out before the announcement, so it is always already waiting when
            # the host opens the port (pyserial flushes it there): same bytes every run.
            self.wall = WallClock(self.controller.cycle_s)  # cycle 0 is now, not at build
            self.session.start(self.now())
            self._send()
            self.out.announce(self)
            code = self._loop()
        except PortError as exc:
            print(f"valter-emulator: {exc}", file=sys.stderr)
            code = EXIT_FAILURE
        finally:
            self.out.summary(self)
            self.close()
        return EXIT_FAILURE if self.out.failed else code

    def close(self) -> None:
        if self.truth is not None:
            self.truth.close()
            self.truth = None
        self.serial.close()
        self.terminal.port.close()
        self._wakeup.close()

    def _flushed(self) -> bool:
        session = self.session
        return (not session.link_up or session.unacknowledged == 0) and self.serial.pending == 0

    def _shutdown(self) -> int:
        """SIGINT/SIGTERM or lost stdout: stop the arm, end ALTER (ABORT), flush, close."""
        if self._wakeup.signal is not None:
            self.session.emit("shutdown", signal=signal.Signals(self._wakeup.signal).name)
        self.session.shutdown()
        self._cycle()
        deadline = time.monotonic() + 1.0
        while not self._flushed() and time.monotonic() < deadline:
            when = self.serial.next_time()
            timeout = 0.01 if when is None else max(0.0, min(0.01, when - self.now()))
            self._service(*self._wait(timeout))
        return EXIT_OK

    def _finished(self) -> int | None:
        """The exit code once the run is over, else None."""
        if self._wakeup.signal is not None or self.out.failed:
            return self._shutdown()
        if self._done is None:
            return None
        code, flush_deadline = self._done
        if self._flushed():
            return code
        if time.monotonic() > flush_deadline:  # the host has gone: the result stands
            print(
                f"valter-emulator: the link did not flush within {FLUSH_TIMEOUT_S:g} s "
                f"({self.session.unacknowledged} messages unacknowledged); exiting anyway",
                file=sys.stderr,
            )
            self.flushed = False
            return code
        return None

    # --- the loop ------------------------------------------------------------------------

    def _loop(self) -> int:
        grace = self.options.lockstep_grace
        wait_since = time.monotonic()
        while True:
            code = self._finished()
            if code is not None:
                return code
            if self.clock is None:
                timeout = self._wall_step()
                if timeout is None:
                    continue
            elif self.controller.running:
                waited = time.monotonic() - wait_since
                ready = self._lockstep_ready()
                if ready or waited >= grace:
                    if not ready and self.session.alter is None:
                        self._gave_up = self.session.progress()
                    # poll next time only for a host that answers within the spin time
                    self._spin_ok = waited < SPIN_S
                    self._cycle()
                    wait_since = time.monotonic()
                    continue
                # a fast host answers within microseconds: select's wake-up would add to it
                data = self.serial.poll(SPIN_S) if self._spin_ok else b""
                if data:
                    self.session.on_bytes(data, self.now())
                    self._send()
                    continue
                timeout = grace - waited
            else:
                timeout = grace if self._idle_deadline() is not None or self._done else None
                wait_since = time.monotonic()
            self._service(*self._wait(None if timeout is None else max(0.0, timeout)))

    def _wall_step(self) -> float | None:
        """Wall clock: how long to wait for the next deadline, or None: the cycle ran."""
        now = time.monotonic()
        due = self.wall.due(self.controller.cycle + 1)
        if now < due:
            times = (self.session.next_deadline(), self.serial.next_time())
            return min([due - now, *(t - now for t in times if t is not None)])
        late = now - due
        self.session.started_late_s = late
        if self.lateness.record(late):
            self.session.emit("late_cycle", late_ms=round(1e3 * late, 3))
            # This process did not run for over a cycle (a paused host): re-anchor the
            # schedule instead of running the lost cycles back to back, and first take the
            # bytes that arrived meanwhile (the host's replies).
            self.wall.t0 += late
            self._service(*self._wait(0.0))
        self._cycle(due)
        return None

    def _idle_deadline(self) -> float | None:
        """The earliest virtual time a link timer or held output needs, or None."""
        pending = (self.session.next_deadline(), self.serial.next_time())
        times = [t for t in pending if t is not None]
        return min(times) if times else None

    def _standing_still(self) -> bool:
        return self.clock is not None and not self.controller.running

    def _lockstep_ready(self) -> bool:
        """Lockstep: may the next cycle run now? As the session says, except at once while
        muted (nothing can arrive), and without ALTER one grace at most per wait for a host
        that makes no progress (the program runs on instead of crawling)."""
        if self.serial.muted:
            return True
        if self.session.alter is None and self._gave_up == self.session.progress():
            return True
        return self.session.lockstep_ready()

    def _wait(self, timeout: float | None) -> tuple[bool, bool]:
        """Wait for input; returns whether (serial, terminal) may have bytes."""
        terminal_fd = self.terminal.port.fileno()
        fds = [self._wakeup.fileno(), terminal_fd]
        serial_fd = self.serial.fileno()
        if serial_fd is not None:
            fds.append(serial_fd)
        elif timeout is None or timeout > POLL_S:
            timeout = POLL_S
        ready, _, _ = select.select(fds, [], [], timeout)
        if self._wakeup.fileno() in ready:
            self._wakeup.drain()
        if self.clock is not None and not self.controller.running:
            # virtual time moves to the next timer once the line is quiet, or after a grace
            # period even if it is not (a host repeating REP must not freeze held output)
            stale = time.monotonic() - self._idle_moved >= self.options.lockstep_grace
            deadline = self._idle_deadline()
            if deadline is not None and (not ready or stale):
                self.clock.idle_until(deadline)
                self._idle_moved = time.monotonic()
        return serial_fd is None or serial_fd in ready, terminal_fd in ready

    def _service(self, serial: bool = True, terminal: bool = True) -> None:
        """Read the ports that have bytes, run the link timers, write what is due."""
        self.serial.update_mute(self.controller.cycle, self._standing_still())
        data = self.serial.read() if serial else b""
        if data:
            self.session.on_bytes(data, self.now())
        typed = self.terminal.port.read() if terminal else b""
        if typed:
            self.terminal.on_bytes(typed)
        self.session.tick(self.now())
        self._check_program_start()
        self._send()
        self.out.events(self.session.events)

    def _send(self, deadline: float | None = None) -> None:
        """Queue the session's output, hand the port what is due; ``deadline``: this is
        the output of the wall-clock cycle due then (followed to the port)."""
        self.request_timing.send(self.session.data_to_send(), self.now(), deadline)

    def _check_program_start(self) -> None:
        running = self.controller.running
        if running and not self._was_running:
            self.session.emit("program_start", name=self.controller.status().program)
        self._was_running = running

    def _cycle(self, deadline: float | None = None) -> None:
        """Apply the next cycle's scheduled faults, run it (wall: due at ``deadline``), send."""
        cycle = self.controller.cycle + 1
        schedule = self.serial.schedule
        if self.clock is not None:
            self.clock.advance(cycle)
        self.serial.update_mute(cycle, self._standing_still())
        if cycle == schedule.estop_at:
            self.session.emit("estop", next_cycle=cycle)
            self.controller.stop(ErrorCode.ESTOP, "*E-STOP*: arm power off")
        if cycle == schedule.reopen_at:
            path, dropped = self.serial.reopen()
            self.request_timing.forget()
            self.session.start(self.now())
            self.session.emit("port_reopened", serial=path, dropped_bytes=dropped)
        result = self.session.run_cycle(self.now())
        self._send(deadline)  # the request first: the host is waiting for it
        if result.events:
            self.terminal.show(result.events)
            for event in self.session.events:
                ends = event["event"] == "program_end" and self.options.exit_when_done
                if ends and self._done is None:
                    code = EXIT_FAILURE if event["reason"] == "error" else EXIT_OK
                    self._done = (code, time.monotonic() + FLUSH_TIMEOUT_S)
        self._check_program_start()
        self.session.tick(self.now())
        self._send()
        self.out.events(self.session.events)
