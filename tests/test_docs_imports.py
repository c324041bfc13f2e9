"""Every import of the project's modules that a code block of the docs shows works as
written: a reader who copies an example gets the module and the names it names
(docs/val2-subset.md once showed ``emulator.alter``, renamed ``emulator.offset``)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
        *sorted((ROOT / "protocols").glob("*.md"))]  # fmt: skip
OURS = r"(?:valter|gateway|emulator|bench)\b"


def _imports() -> list[tuple[str, str, tuple[str, ...]]]:
    """(doc, module, names) of each ``from M import a, b`` and ``import M`` line of a
    project module (valter, gateway, emulator, bench) in a fenced block."""
    found = []
    for doc in DOCS:
        for block in re.findall(r"```[a-z]*\n(.*?)```", doc.read_text(), flags=re.S):
            for line in block.splitlines():
                if m := re.match(rf"\s*from ({OURS}[\w.]*) import ([^#]+)", line):
                    names = [n.split(" as ")[0].strip() for n in m[2].strip("() \n").split(",")]
                    found.append((doc.name, m[1], tuple(n for n in names if n)))
                elif m := re.match(rf"\s*import ({OURS}[\w.]*)", line):
                    found.append((doc.name, m[1], ()))
    return found


def test_the_docs_show_imports_to_check():
    assert len(_imports()) >= 4


@pytest.mark.parametrize(("doc", "module", "names"), _imports())
def test_a_documented_import_works(doc, module, names):
    mod = importlib.import_module(module)
    for name in names:
        if not hasattr(mod, name):
            importlib.import_module(f"{module}.{name}")  # a submodule
