"""The emulator's timing defaults: docs/emulator.md's statements checked against the code (the
v1 text said "L = 2 at 9600, else 1", false with 4 or more feedback joints at 19200)."""

from __future__ import annotations

import re
from pathlib import Path

from valter.protocol.timing import BAUD_RATES, budget

DOC = Path(__file__).resolve().parent.parent / "docs" / "emulator.md"


def test_the_reply_lead_table_is_the_budgets() -> None:
    text = DOC.read_text()
    table = text[text.index("<!-- reply-lead-table -->") : text.index("<!-- /reply-lead-table -->")]
    rows = {
        int(m[1]): m[2].split(" | ") for m in re.finditer(r"^\| (\d+) \| (.*) \|$", table, re.M)
    }
    assert sorted(rows) == list(BAUD_RATES)
    for baud, cells in rows.items():
        for n, cell in enumerate(cells):
            b = budget(baud, feedback_joints=n)
            assert cell == (str(b.reply_lead) if b.fits else "-"), (baud, n)
    assert "L = 2 at 9600, else 1" not in text


def test_the_documented_default_tolerance_is_the_budgets() -> None:
    from emulator.cli import build_parser

    line = next(x for x in DOC.read_text().splitlines() if x.startswith("| `--timeout-cycles`"))
    shown = " ".join(build_parser().format_help().split())  # --help said "27 at 9600"
    for baud in BAUD_RATES:
        assert f"{budget(baud).default_timeout_cycles} at {baud}" in line
        assert f"{budget(baud).default_timeout_cycles} at {baud}" in shown

    def tolerance(baud: int, n: int) -> str:
        return str(budget(baud, feedback_joints=n).default_timeout_cycles)

    three = ", ".join(tolerance(b, 3) for b in BAUD_RATES)
    more = ", ".join(tolerance(19200, n) for n in (4, 5, 6))
    assert f"with 3 joints {three};" in line and f"{more} at 19200" in line


def test_a_configuration_that_does_not_fit_the_line_is_refused() -> None:  # TIM-5
    import subprocess
    import sys

    args = ["--pty", "--no-truth", "--baud", "9600", "--feedback-joints", "6"]
    done = subprocess.run(
        [sys.executable, "-m", "emulator.cli", *args], capture_output=True, text=True, timeout=30
    )
    assert done.returncode == 2
    assert "9600 baud" in done.stderr and "6 feedback joints" in done.stderr
    assert "TIM-5" in done.stderr
