"""Command-line helpers shared by valter's processes and tools.

:func:`add_field` declares an option from a :mod:`valter.schema` kind, so a flag is
checked by the same rule (range, unit, finiteness) as the TOML key or payload field it
sets, and its ``--help`` says what is allowed; :func:`add_record_flags` does it for every
field of a :class:`~valter.schema.Record`; :func:`join_negative_vectors` lets a vector
with a negative first component follow its flag; :func:`read_text_file` reads a file named
on a command line, bounded, and :func:`parse_text` parses what it read;
:func:`check_output_file` tells before any work whether a file named by a flag can be written;
:class:`OneLineParser` is the ArgumentParser of every command, whose usage errors are one line.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn, TypeVar

from valter.schema import Bool, Enum, FieldPlan, Kind, List, fields_of

#: Longest configuration file read, in bytes (valter's are a few KB).
MAX_FILE_BYTES = 1_048_576

T = TypeVar("T")

#: what a ``type=int`` or ``type=float`` option allows, for argparse's "invalid ... value"
_PLAIN_TYPES = {"int": "an integer", "float": "a number"}
_PLAIN_TYPE = re.compile(r"invalid (int|float) value: .*\Z", re.S)
_NEGATIVE_VECTOR = re.compile(r"^-[0-9.][0-9.eE+-]*(,[0-9.eE+-]*)+$")


class OneLineParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose usage error is the one line
    ``PROG: error: MESSAGE`` on stderr (the message names the flag, the bad value and,
    for a :func:`field_type`, what is allowed), exit 2. argparse prints the whole usage
    block before it, which buries the line under the option list; ``--help`` still shows
    the usage. argparse's "invalid int value: 'x'" gains what is allowed. Its sub-command
    parsers are of this class too (argparse's default)."""

    def error(self, message: str) -> NoReturn:
        plain = _PLAIN_TYPE.search(message)
        if plain:
            message += f"; allowed: {_PLAIN_TYPES[plain[1]]}"
        self.exit(2, f"{self.prog}: error: {message}\n")


def join_negative_vectors(argv: Sequence[str]) -> list[str]:
    """Write ``--flag -1,0,0`` as ``--flag=-1,0,0``.

    argparse takes a value that starts with ``-`` for an option unless it looks like one
    negative number, so comma-separated vectors (a TOOL transform, a beam direction, an
    offset) with a negative first component would be refused. A comma never appears in an
    option name, so joining such a value to the option before it changes nothing else."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if arg.startswith("--") and "=" not in arg and _NEGATIVE_VECTOR.match(nxt):
            out.append(f"{arg}={nxt}")
            i += 2
        else:
            out.append(arg)
            i += 1
    return out


def field_type(kind: Kind, flag: str = "") -> Callable[[str], Any]:
    """An argparse ``type=`` that parses with ``kind`` and, on a bad value, raises
    :class:`argparse.ArgumentTypeError` with what is allowed (so argparse exits 2 with
    one line naming the flag and the value)."""

    def parse(text: str) -> Any:
        try:
            return kind.parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = flag.lstrip("-") or type(kind).__name__.lower()
    return parse


def field_help(kind: Kind, doc: str, default: Any = None) -> str:
    """``doc`` followed by what ``kind`` allows (range and unit) and the default."""
    shown = ""
    if default is not None and default is not dataclasses.MISSING:
        value = ",".join(map(str, default)) if isinstance(default, tuple) else default
        shown = f"; default {value}" if value != "" else "; default empty"
    return f"{doc} ({kind.describe()}{shown})".replace("%", "%%")


def add_field(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    flag: str,
    kind: Kind,
    doc: str,
    *,
    default: Any = None,
    repeat: bool = False,
    **kwargs: Any,
) -> argparse.Action:
    """``parser.add_argument(flag, ...)`` for a value of ``kind`` documented by ``doc``.

    A :class:`~valter.schema.Bool` becomes ``--flag/--no-flag``. ``repeat`` makes the flag
    repeatable, each occurrence one item of the :class:`~valter.schema.List` ``kind``
    (like ``--connect A --connect B``). Other keyword arguments (``dest``, ``metavar``,
    ``required``, ``help`` to override the generated text) go to ``add_argument``.
    """
    kwargs.setdefault("help", field_help(kind, doc, default))
    if isinstance(kind, Bool):
        return parser.add_argument(
            flag, action=argparse.BooleanOptionalAction, default=default, **kwargs
        )
    if repeat:
        item = kind.item if isinstance(kind, List) else kind
        return parser.add_argument(
            flag, action="append", type=field_type(item, flag), default=default, **kwargs
        )
    return parser.add_argument(flag, type=field_type(kind, flag), default=default, **kwargs)


def add_record_flags(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    record: type,
    *,
    repeat: Sequence[str] = (),
    note: Callable[[FieldPlan], str] | None = None,
) -> None:
    """One ``--kebab-case`` flag per field of the :class:`~valter.schema.Record` class
    ``record`` (dest: the field name; default None, so a flag not given can be told from
    one given; the help shows the field's default). ``repeat`` names list fields whose
    flag is given once per item; ``note`` adds text to a field's help."""
    for plan in fields_of(record):
        flag = "--" + plan.name.replace("_", "-")
        kind, repeated = plan.kind, plan.name in repeat
        shown = kind.item if repeated and isinstance(kind, List) else kind
        metavar = plan.metavar
        if isinstance(kind, Enum):
            metavar = "{" + ",".join(kind.choices) + "}"
        extra = note(plan) if note else ""
        text = field_help(shown, plan.doc + extra, plan.default)
        add_field(
            parser,
            flag,
            kind,
            plan.doc,
            dest=plan.name,
            repeat=repeated,
            metavar=None if isinstance(kind, Bool) else metavar,
            help=text,
        )


def read_text_file(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of the file ``path`` (a config file named by a flag). ValueError,
    naming the file, if it cannot be read, is longer than ``max_bytes`` (so /dev/zero or a
    huge file is refused after reading that much) or is not UTF-8."""
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror})") from None
    if len(data) > max_bytes:
        raise ValueError(f"{path}: larger than {max_bytes} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def check_output_file(path: str | Path, flag: str) -> None:
    """ValueError ``FLAG PATH: ...`` unless ``path`` names a file this process could write:
    an existing file other than a folder that opens for writing (it is not truncated
    here), or a new name in an existing folder that may be written. Called before a long
    run, so a bad output path is a usage error at once, not a traceback after the work.
    (A device such as /dev/full passes: a failed write at the end is still the caller's
    to report.)"""
    path = Path(path)
    where = f"{flag} {path}"
    if path.is_dir():
        raise ValueError(f"{where}: is a folder; allowed: a file path")
    if path.exists():
        try:  # appends nothing, truncates nothing; a FIFO without a reader does not block
            os.close(os.open(path, os.O_WRONLY | os.O_APPEND | os.O_NONBLOCK))
        except OSError as exc:
            raise ValueError(f"{where}: cannot be written ({exc.strerror})") from None
        return
    parent = path.parent
    if not parent.is_dir():
        raise ValueError(f"{where}: {parent} is not an existing folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{where}: folder {parent} cannot be written")


def parse_text(
    text: str,
    source: str | Path,
    loads: Callable[[str], T],
    syntax: str,
    nests: str = "objects or arrays",
) -> T:
    """``loads(text)``, the text of ``source`` (a file, or the flag that gave it inline) in
    ``syntax`` (``"JSON"``, ``"JSON5"``, ``"TOML"``). ValueError naming ``source`` if it is
    not valid ``syntax``, or if its ``nests`` are nested deeper than the parser recurses
    (json, json5 and tomllib parse nesting recursively: a few thousand ``[`` raise
    RecursionError)."""
    try:
        return loads(text)
    except ValueError as exc:
        raise ValueError(f"{source}: not valid {syntax} ({exc})") from None
    except RecursionError:
        raise ValueError(f"{source}: {nests} nested too deeply") from None


def check_out_folder(out: Path, marks: tuple[Path, ...]) -> None:
    """ValueError ``--out OUT ...`` unless ``out`` is a new folder, an empty one, or one
    holding any of ``marks`` (the files this tool wrote there before: it may replace its
    own files, never someone else's)."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is not a folder")
    if out.is_dir() and any(out.iterdir()) and not any(m.exists() for m in marks):
        raise ValueError(f"--out {out} holds files of something else; give a new or empty folder")
