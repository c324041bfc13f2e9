"""The VAL-II terminal monitor: one command line in, the text the terminal shows out.

No I/O of its own (the process wires it to the terminal pty); LOAD reads the program file
through the ``read_file`` function it is given. Commands (case-insensitive, abbreviations
as listed): ``LOAD file``, ``EXECUTE name`` (``EX``), ``ABORT`` (``A``), ``WHERE`` (``W``),
``STATUS`` (``ST``), ``SPEED [percent]`` (``SP``). Errors are printed VAL-II style between
asterisks, e.g. ``*Unknown command* FOO``. The prompt is ``.`` as on the real monitor.
The output layout of WHERE and STATUS is the project's model of the VAL-II monitor (no
manual page was available): locations in mm and degrees, joints in degrees, DH convention.
"""

from __future__ import annotations

import errno
from collections.abc import Callable

from emulator.controller import Controller
from emulator.events import AlterEnded, AlterStarted, ControllerError, Event, ProgramEnded, Typed
from emulator.program import MAX_PROGRAM_BYTES, ProgramError
from valter.protocol.messages import AlterMode

PROMPT = "."
COMMANDS = ("LOAD", "EXECUTE", "ABORT", "WHERE", "STATUS", "SPEED")
_ALIASES = {
    "LOAD": "LOAD",
    "EX": "EXECUTE",
    "EXEC": "EXECUTE",
    "EXECUTE": "EXECUTE",
    "A": "ABORT",
    "ABORT": "ABORT",
    "W": "WHERE",
    "WHERE": "WHERE",
    "ST": "STATUS",
    "STATUS": "STATUS",
    "SP": "SPEED",
    "SPEED": "SPEED",
}
_COLUMN = 10


def _read_text(path: str) -> str:
    """The file's text, at most :data:`MAX_PROGRAM_BYTES` (OSError EFBIG beyond: a LOAD
    of /dev/zero must not stall the controller's loop filling its memory)."""
    with open(path, "rb") as f:
        data = f.read(MAX_PROGRAM_BYTES + 1)
    if len(data) > MAX_PROGRAM_BYTES:
        raise OSError(errno.EFBIG, f"larger than {MAX_PROGRAM_BYTES} bytes")
    return data.decode("ascii", errors="replace")


def _row(values: tuple[float, ...] | list[float]) -> str:
    return "".join(f"{v:{_COLUMN}.2f}" for v in values)


def _header(names: tuple[str, ...]) -> str:
    return "".join(f"{n:>{_COLUMN}}" for n in names)


def describe_mode(mode: AlterMode, internal: bool) -> str:
    """``"external, mode 3 (cumulative, WORLD)"`` and the like."""
    kind = "internal" if internal else "external"
    cumulative = "cumulative" if mode & AlterMode.CUMULATIVE else "non-cumulative"
    frame = "WORLD" if mode & AlterMode.WORLD else "TOOL"
    return f"{kind}, mode {int(mode)} ({cumulative}, {frame})"


def format_event(event: Event) -> str | None:
    """The terminal line for a controller event (TYPE output, errors, program end)."""
    if isinstance(event, Typed):
        return event.text
    if isinstance(event, ControllerError):
        return event.message
    if isinstance(event, ProgramEnded):
        return f"Program {event.name} {event.reason}"
    if isinstance(event, AlterStarted):
        return f"ALTER on: {describe_mode(event.mode, event.internal)}"
    if isinstance(event, AlterEnded):
        return f"ALTER off: {event.reason.name.lower().replace('_', ' ')}"
    return None


class Monitor:
    """The command interpreter of the terminal port, driving one :class:`Controller`."""

    def __init__(self, controller: Controller, read_file: Callable[[str], str] = _read_text):
        self.controller = controller
        self.read_file = read_file

    def handle(self, line: str) -> str:
        """Execute one command line; returns the output (possibly empty), no trailing newline."""
        words = line.strip().split(None, 1)
        if not words:
            return ""
        word, rest = words[0].upper(), (words[1].strip() if len(words) > 1 else "")
        command = _ALIASES.get(word)
        if command is None:
            return f"*Unknown command* {words[0]} (commands: {', '.join(COMMANDS)})"
        return getattr(self, f"_{command.lower()}")(rest)

    def _load(self, rest: str) -> str:
        if not rest:
            return "*Missing argument*: LOAD needs a file name"
        try:
            text = self.read_file(rest)
        except OSError as exc:
            return f"*File not found* {rest}: {exc.strerror or exc}"
        try:
            parsed = self.controller.load(text, rest)
        except ProgramError as exc:
            return f"*Invalid program* {exc}"
        lines = [f".PROGRAM {name}()" for name in parsed.programs]
        count = len(parsed.locations) + len(parsed.precision_points)
        if count:
            lines.append(f".LOCATIONS ({count})")
        return "\n".join(lines) if lines else "*Empty file*: no .PROGRAM or .LOCATIONS"

    def _execute(self, rest: str) -> str:
        if not rest or len(rest.split()) != 1:
            return "*Missing argument*: EXECUTE needs one program name"
        try:
            self.controller.execute(rest)
        except ValueError as exc:
            return str(exc)
        return ""

    def _abort(self, rest: str) -> str:
        if rest:
            return "*Invalid argument*: ABORT takes no arguments"
        status = self.controller.status()
        if status.program is None:
            return "*No program running*"
        self.controller.abort()
        return f"Program {status.program} aborted"

    def _where(self, rest: str) -> str:
        if rest:
            return "*Invalid argument*: WHERE takes no arguments"
        where = self.controller.where()
        return "\n".join(
            (
                _header(("X", "Y", "Z", "O", "A", "T")),
                _row(where.location.as_tuple()),
                _header(("J1", "J2", "J3", "J4", "J5", "J6")),
                _row(where.joints),
                "  " + " ".join(where.config.keywords),
            )
        )

    def _status(self, rest: str) -> str:
        if rest:
            return "*Invalid argument*: STATUS takes no arguments"
        s = self.controller.status()
        program = s.program
        if program is not None:
            program += f", line {s.line}" if s.line is not None else ", at .END"
        alter = describe_mode(s.alter_mode, s.alter_internal) if s.alter_mode is not None else "off"
        lines = [
            f"Program: {program or 'none'}   State: {s.state}",
            f"Monitor speed: {s.monitor_speed:g}   Program speed: {s.program_speed:g}",
            f"ALTER: {alter}",
            f"Cycle: {s.cycle}   Time: {s.time:.3f} s",
            f"Programs loaded: {', '.join(s.programs) or 'none'}",
        ]
        if s.error:
            lines.append(f"Last error: {s.error}")
        return "\n".join(lines)

    def _speed(self, rest: str) -> str:
        if not rest:
            return f"Monitor speed: {self.controller.monitor_speed:g}"
        try:
            value = float(rest)
        except ValueError:
            return f"*Invalid argument* {rest}: SPEED needs a number in (0, 100]"
        try:
            self.controller.monitor_speed = value
        except ValueError as exc:
            return f"*Invalid argument* {exc}"
        return ""
