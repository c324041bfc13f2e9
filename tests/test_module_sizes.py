"""Issue 10: no module over 400 lines and no class over 250 in the tree's Python (the
library, both processes, the benchmarks and the tests, the CLIs' argument tables included):
a module longer than that usually holds two jobs."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("src", "gateway", "emulator", "bench", "tests")
MODULE_LINES, CLASS_LINES = 400, 250


def _sources() -> list[Path]:
    return sorted(p for folder in FOLDERS for p in (ROOT / folder).rglob("*.py"))


def test_the_tree_has_python_to_measure() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in _sources()}
    assert {"gateway/loop.py", "emulator/cli.py", "src/valter/protocol/link.py"} <= names


def test_no_module_over_400_lines_and_no_class_over_250() -> None:
    too_long = []
    for path in _sources():
        text = path.read_text(encoding="utf-8")
        where = path.relative_to(ROOT).as_posix()
        if (n := len(text.splitlines())) > MODULE_LINES:
            too_long.append(f"{where}: {n} lines (at most {MODULE_LINES})")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef):
                n = node.end_lineno - node.lineno + 1
                if n > CLASS_LINES:
                    too_long.append(f"{where}: class {node.name} {n} lines (at most {CLASS_LINES})")
    assert not too_long, "\n".join(too_long)
