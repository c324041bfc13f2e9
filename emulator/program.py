"""Parser for the VAL-II program subset the emulator runs (see docs/val2-subset.md).

A program file holds one or more ``.PROGRAM name()`` ... ``.END`` blocks and optional
``.LOCATIONS`` ... ``.END`` sections. Statements are parsed into the typed, immutable
records of :mod:`emulator.statements` (expressions: :mod:`emulator.expressions`);
``FOR`` ... ``END`` loops are compiled into a flat instruction list with jump targets so
the interpreter is a simple program counter. Units: locations in mm and
degrees (X, Y, Z, O, A, T, WORLD frame), precision points in degrees (J1..J6), distances
in mm, DELAY in seconds. Angles are stored as written; the controller wraps them.
"""

from __future__ import annotations

import math
import re

from emulator import statements as st
from emulator.expressions import Expr, parse_expr

SHOWN_CHARS = 80  # of a bad statement, in an error message
#: Longest program file read (``--program``, the terminal's LOAD), in bytes; /dev/zero,
#: /dev/urandom or a wrong file is refused after reading this much instead of filling
#: the memory.
MAX_PROGRAM_BYTES = 4 * 1_048_576


class ProgramError(ValueError):
    """A malformed or unsupported program line; names the file, line and statement."""

    def __init__(self, filename: str, line: int, statement: str, message: str) -> None:
        self.filename = filename
        self.line = line
        self.statement = statement
        self.message = message
        shown = statement.strip()
        if len(shown) > SHOWN_CHARS:  # a binary file's "line" can be kilobytes long
            shown = shown[:SHOWN_CHARS] + "..."
        super().__init__(f"{filename}, line {line}: {message}: {shown!r}")


# --- the parser --------------------------------------------------------------------------

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_.]*$")
_PROGRAM_HEADER = re.compile(r"^\.PROGRAM\s+([A-Za-z][A-Za-z0-9_.]*)\s*(\(\s*\))?\s*$", re.I)
CONFIG_KEYWORDS = ("RIGHTY", "LEFTY", "ABOVE", "BELOW", "FLIP", "NOFLIP")
STATEMENTS = (
    "MOVE",
    "MOVES",
    "APPRO",
    "APPROS",
    "DEPART",
    "DEPARTS",
    "SPEED",
    "BREAK",
    "DELAY",
    "TOOL",
    "TYPE",
    "FOR",
    "END",
    "ALTON",
    "ALTOUT",
    "ALTOFF",
    *CONFIG_KEYWORDS,
    "name = expression",
)
_RESERVED = {s for s in STATEMENTS if " " not in s} | {"TO", "STEP", "ALWAYS", "INTERNAL", "NULL"}


def _strip_comment(text: str) -> str:
    """Drop a ``;`` comment unless it is inside a string."""
    quoted = False
    for i, ch in enumerate(text):
        if ch == '"':
            quoted = not quoted
        elif ch == ";" and not quoted:
            return text[:i]
    return text


def _split_args(text: str) -> list[str]:
    """Split on commas outside quotes and parentheses."""
    parts, depth, quoted, current = [], 0, False, []
    for ch in text:
        if ch == '"':
            quoted = not quoted
        elif not quoted and ch == "(":
            depth += 1
        elif not quoted and ch == ")":
            depth -= 1
        if ch == "," and depth == 0 and not quoted:
            parts.append("".join(current))
            current = []
        else:
            current.append(ch)
    parts.append("".join(current))
    return [p.strip() for p in parts]


def _name(text: str, what: str) -> str:
    if not _NAME.match(text) or text.upper() in _RESERVED:
        raise ValueError(f"bad {what} name {text!r} (a letter, then letters, digits, _ or .)")
    return text


def _target(text: str) -> st.Target:
    text = text.strip()
    if text.startswith("#"):
        return st.Target(_name(text[1:], "precision point").upper(), precision=True)
    return st.Target(_name(text, "location").upper())


def _args(rest: str, count: int, keyword: str) -> list[str]:
    args = _split_args(rest) if rest.strip() else []
    if len(args) != count or any(not a for a in args):
        raise ValueError(f"{keyword} takes {count} argument(s), got {len(args)}")
    return args


def _parse_alton(rest: str) -> st.Alton:
    words = rest.split()
    internal = bool(words) and words[0].upper() == "INTERNAL"
    if internal:
        words = words[1:]
    if len(words) != 1:
        raise ValueError("ALTON takes [INTERNAL] and one mode number 0..3")
    try:
        mode = int(words[0])
    except ValueError:
        raise ValueError(f"ALTON mode must be an integer 0..3, got {words[0]!r}") from None
    if not 0 <= mode <= 3:
        raise ValueError(f"ALTON mode {mode} out of range 0..3 (bit 0 CUMULATIVE, bit 1 WORLD)")
    return st.Alton(mode, internal)


def _parse_for(rest: str) -> tuple[str, Expr, Expr, Expr]:
    m = re.match(
        r"^([A-Za-z][A-Za-z0-9_]*)\s*=\s*(.+?)\s+TO\s+(.+?)(?:\s+STEP\s+(.+))?$", rest, re.I
    )
    if not m:
        raise ValueError("FOR needs the form FOR var = start TO stop [STEP step]")
    step = parse_expr(m.group(4) or "1")
    if step.constant == 0:
        raise ValueError("FOR STEP must not be 0")
    return (
        _name(m.group(1), "variable").upper(),
        parse_expr(m.group(2)),
        parse_expr(m.group(3)),
        step,
    )


def _parse_type(rest: str) -> st.TypeOut:
    items: list[str | Expr] = []
    for arg in _split_args(rest) if rest.strip() else []:
        if arg.startswith('"'):
            if len(arg) < 2 or not arg.endswith('"'):
                raise ValueError(f"unterminated string {arg!r}")
            items.append(arg[1:-1])
        else:
            items.append(parse_expr(arg))
    return st.TypeOut(tuple(items))


def _parse_statement(text: str) -> st.Statement | None:
    """Parse one statement; None for FOR/END, which the caller links up."""
    m = re.match(r"^([A-Za-z][A-Za-z0-9_.]*)\s*(.*)$", text)
    if not m:
        raise ValueError("unknown statement")
    keyword, rest = m.group(1).upper(), m.group(2)
    if rest.startswith("=") and keyword not in _RESERVED:
        return st.Assign(_name(m.group(1), "variable").upper(), parse_expr(rest[1:]))
    if keyword in ("MOVE", "MOVES"):
        return st.Move(_target(_args(rest, 1, keyword)[0]), keyword == "MOVES")
    if keyword in ("APPRO", "APPROS"):
        target, distance = _args(rest, 2, keyword)
        return st.Appro(_target(target), parse_expr(distance), keyword == "APPROS")
    if keyword in ("DEPART", "DEPARTS"):
        return st.Depart(parse_expr(_args(rest, 1, keyword)[0]), keyword == "DEPARTS")
    if keyword == "SPEED":
        words = rest.split()
        always = bool(words) and words[-1].upper() == "ALWAYS"
        value = " ".join(words[:-1] if always else words)
        percent = parse_expr(value)
        if percent.constant is not None and not 0 < percent.constant <= 100:
            raise ValueError(f"SPEED {percent.constant:g} out of range (0, 100] percent")
        return st.Speed(percent, always)
    if keyword in ("BREAK", "ALTOFF", *CONFIG_KEYWORDS):
        if rest.strip():
            raise ValueError(f"{keyword} takes no arguments")
        if keyword == "BREAK":
            return st.Break()
        return st.Altoff() if keyword == "ALTOFF" else st.Config(keyword)
    if keyword == "DELAY":
        seconds = parse_expr(_args(rest, 1, keyword)[0])
        if seconds.constant is not None and seconds.constant < 0:
            raise ValueError(f"DELAY {seconds.constant:g} s is negative")
        return st.Delay(seconds)
    if keyword == "TOOL":
        arg = _args(rest, 1, keyword)[0]
        return st.Tool(None if arg.upper() == "NULL" else _name(arg, "location").upper())
    if keyword == "TYPE":
        return _parse_type(rest)
    if keyword == "ALTON":
        return _parse_alton(rest)
    if keyword == "ALTOUT":
        values = tuple(parse_expr(a) for a in _args(rest, 6, keyword))
        return st.Altout(values)  # type: ignore[arg-type]
    if keyword in ("FOR", "END"):
        return None
    raise ValueError(f"unknown statement {keyword} (supported: {', '.join(STATEMENTS)})")


def _parse_location(text: str, precision: bool) -> tuple[str, tuple[float, ...]]:
    words = text.split()
    name = words[0][1:] if precision else words[0]
    _name(name, "precision point" if precision else "location")
    if len(words) != 7:
        what = "J1..J6" if precision else "X Y Z O A T"
        raise ValueError(f"a location line is: name {what} (6 numbers), got {len(words) - 1}")
    try:
        values = tuple(float(w) for w in words[1:])
    except ValueError:
        raise ValueError("location values must be numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise ValueError("location values must be finite")
    return name.upper(), values


def parse_program_file(text: str, filename: str = "<program>") -> st.ProgramFile:
    """Parse a whole program file; raises ProgramError naming file, line and statement.

    Names (programs, locations, variables) are case-insensitive and stored upper-case.
    """
    programs: dict[str, st.Program] = {}
    locations: dict[str, tuple[float, ...]] = {}
    points: dict[str, tuple[float, ...]] = {}
    section: str | None = None  # "PROGRAM" or "LOCATIONS"
    name = ""
    lines: list[st.Line] = []
    open_fors: list[tuple[int, int, str]] = []  # (index, line number, text)
    start_line = 0

    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = _strip_comment(raw).strip()
        if not stripped:
            continue
        upper = stripped.upper()
        try:
            if section is None:
                if upper.startswith(".PROGRAM"):
                    m = _PROGRAM_HEADER.match(stripped)
                    if not m:
                        raise ValueError("expected .PROGRAM name()")
                    name, section, lines, start_line = m.group(1).upper(), "PROGRAM", [], number
                    if name in programs:
                        raise ValueError(f"program {name} defined twice")
                elif upper == ".LOCATIONS":
                    section = "LOCATIONS"
                else:
                    raise ValueError("expected .PROGRAM name() or .LOCATIONS")
            elif upper == ".END":
                if section == "PROGRAM":
                    if open_fors:
                        _, for_line, for_text = open_fors[-1]
                        raise ProgramError(filename, for_line, for_text, "FOR without END")
                    programs[name] = st.Program(name, tuple(lines))
                section = None
            elif upper.startswith("."):
                raise ValueError(f"unexpected {stripped.split()[0]} inside .{section}")
            elif section == "LOCATIONS":
                loc_name, values = _parse_location(stripped, stripped.startswith("#"))
                table = points if stripped.startswith("#") else locations
                if loc_name in table:
                    raise ValueError(f"location {loc_name} defined twice")
                table[loc_name] = values
            else:
                statement = _parse_statement(stripped)
                if statement is None:
                    statement = _link_loop(stripped, upper, lines, open_fors, number)
                lines.append(st.Line(statement, filename, number, stripped))
        except ValueError as exc:
            if isinstance(exc, ProgramError):
                raise
            raise ProgramError(filename, number, raw, str(exc)) from None
    if section is not None:
        raise ProgramError(
            filename, start_line, f".{section}", f".{section} without .END at end of file"
        )
    return st.ProgramFile(programs, locations, points)


def _link_loop(
    text: str, upper: str, lines: list[st.Line], open_fors: list[tuple[int, int, str]], number: int
) -> st.Statement:
    """Compile FOR/END: patch the ForStart with the index of its ForEnd."""
    if upper.split()[0] == "FOR":
        var, start, stop, step = _parse_for(text[3:].strip())
        open_fors.append((len(lines), number, text))
        return st.ForStart(var, start, stop, step, end=-1)
    if upper != "END":
        raise ValueError("END takes no arguments")
    if not open_fors:
        raise ValueError("END without FOR")
    index, _, _ = open_fors.pop()
    head = lines[index]
    assert isinstance(head.statement, st.ForStart)
    s = head.statement
    linked = st.ForStart(s.var, s.start, s.stop, s.step, end=len(lines))
    lines[index] = st.Line(linked, head.filename, head.number, head.text)
    return st.ForEnd(start=index)
