"""Building an emulator from its options: the controller, the program, the ports, the
ground-truth publisher, the faults and the session that binds them (:func:`build`).

Bad input (a limit out of range, a program that does not parse, a ``--pty-link`` path
that is not the emulator's to replace) is a :class:`SetupError` with exit code 2; a
resource that cannot be had (a port, a Zenoh session) one with exit code 1. Nothing is
left open when :func:`build` raises.
"""

from __future__ import annotations

import sys

from emulator.controller import Controller
from emulator.faults import FaultSchedule, LineFaultRates, LineFaults, RuleFaults
from emulator.monitor import Monitor
from emulator.offset import AlterLimits
from emulator.options import EmulatorOptions
from emulator.ports import OutputLine, PortError, PtyPort, open_serial
from emulator.program import MAX_PROGRAM_BYTES, ProgramError
from emulator.runner import Emulator
from emulator.serial_side import SerialSide
from emulator.session import ControllerSession
from emulator.terminal import Terminal
from emulator.truth import TruthPublisher
from valter.argv import read_text_file
from valter.entry import EXIT_FAILURE, EXIT_USAGE
from valter.kinematics import KinematicsError, Location, Puma560
from valter.protocol import Link
from valter.protocol.timing import Budget, budget, check_fits


class SetupError(Exception):
    """The emulator cannot start: bad input (exit 2) or an unavailable resource (exit 1)."""

    def __init__(self, message: str, exit_code: int = EXIT_USAGE) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def build_controller(options: EmulatorOptions) -> tuple[Controller, Budget]:
    """The controller with its program loaded, and the line budget of ``options.baud``."""
    try:
        tool = Location(*options.tool) if options.tool else None
        robot = Puma560(tool=tool, wrist_limits=not options.no_wrist_limits)
        line = budget(
            options.baud, feedback_joints=options.feedback_joints, reply_lead=options.reply_lead
        )
        check_fits(line)
        timeout = options.timeout_cycles
        limits = AlterLimits(
            options.step_limit_mm,
            options.step_limit_deg,
            options.total_limit_mm,
            options.total_limit_deg,
        )
        controller = Controller(
            robot,
            line.cycle_s,
            tool_frame_flaw=options.tool_frame_flaw,
            alter_limits=limits,
            timeout_cycles=line.default_timeout_cycles if timeout is None else timeout,
            monitor_speed=options.speed,
        )
    except (ValueError, KinematicsError) as exc:
        raise SetupError(str(exc)) from None
    if options.program:
        try:
            text = read_text_file(options.program, MAX_PROGRAM_BYTES)
        except ValueError as exc:  # unreadable, a folder, larger than the cap, not UTF-8
            raise SetupError(f"--program {exc}") from None
        try:
            controller.load(text, options.program)
        except ProgramError as exc:
            raise SetupError(f"--program: {exc}") from None
    if options.execute and options.execute.upper() not in controller.programs:
        known = ", ".join(sorted(controller.programs)) or "none"
        raise SetupError(
            f"--execute {options.execute}: no such program in {options.program} ({known})"
        )
    return controller, line


def _truth(options: EmulatorOptions, controller: Controller) -> TruthPublisher | None:
    if options.no_truth:
        return None
    from valter.bus.config import session_config
    from valter.bus.keys import truth_key
    from valter.security.exposure import exposure_problem_of_config

    try:
        truth_key(options.robot)
    except ValueError as exc:
        raise SetupError(f"--robot: {exc}") from None
    try:
        config = session_config(options.zenoh_config, options.listen, options.connect)
    except ValueError as exc:
        raise SetupError(str(exc), EXIT_FAILURE) from None
    problem = exposure_problem_of_config(config)
    if problem and not options.insecure:
        raise SetupError(problem)
    if problem:
        print(f"valter-emulator: WARNING {problem} (started anyway: --insecure)", file=sys.stderr)
    try:
        return TruthPublisher(config, options.robot, controller)
    except (RuntimeError, ValueError) as exc:
        raise SetupError(str(exc), EXIT_FAILURE) from None


def build(options: EmulatorOptions) -> Emulator:
    """Everything the run needs, from ``options``; raises :class:`SetupError`."""
    controller, line = build_controller(options)
    try:
        rates = LineFaultRates(
            options.drop_rate,
            options.corrupt_rate,
            options.duplicate_rate,
            options.delay_rate,
            options.delay_ms / 1e3,
        )
    except ValueError as exc:
        raise SetupError(str(exc)) from None
    schedule = FaultSchedule(
        options.mute_at, options.mute_cycles, options.estop_at, options.reopen_at
    )
    try:
        serial = open_serial(options.pty, options.pty_link, options.port, options.baud)
    except ValueError as exc:  # a malformed URL, a --pty-link that is not ours to replace
        raise SetupError(str(exc)) from None
    except (PortError, OSError) as exc:
        raise SetupError(str(exc), EXIT_FAILURE) from None
    opened = [serial]
    try:
        terminal = PtyPort()
        opened.append(terminal)
        truth = _truth(options, controller)
    except (PortError, OSError) as exc:
        _close(opened)
        raise SetupError(str(exc), EXIT_FAILURE) from None
    except SetupError:
        _close(opened)
        raise
    session = ControllerSession(
        controller,
        Link(
            rep_timeout=line.rep_timeout_s,
            ack_delay=line.ack_delay_s,
            baud=options.baud,
            control_on_line=not options.lockstep,
        ),
        reply_lead=line.reply_lead,
        feedback_joints=options.feedback_joints,
        on_cycle=truth.publish if truth is not None else None,
        autostart=options.execute,
        receive_baud=options.baud if options.paced or options.lockstep else None,
        lockstep=options.lockstep,
    )
    side = SerialSide(
        serial,
        OutputLine(options.baud, options.paced),
        LineFaults(rates, options.fault_seed, _rule_faults(options)),
        schedule,
        session.emit,
    )
    return Emulator(
        options,
        controller=controller,
        session=session,
        serial=side,
        terminal=Terminal(terminal, Monitor(controller)),
        truth=truth,
    )


def _close(ports: list) -> None:
    for port in ports:
        port.close()


def _rule_faults(options: EmulatorOptions) -> RuleFaults:
    """The conformance suite's rule-breaking faults (protocols/conformance.md)."""
    late = options.break_late_first_request
    return RuleFaults(
        options.break_wrong_cycle,
        options.break_drop_acks,
        late / 1e3 if late else None,
        options.break_version_1,
    )
