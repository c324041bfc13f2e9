"""Check results and the suite's three outputs: a table, JUnit XML, JSON.

A check names the spec rule it verifies (protocols/val2-alter.md, rule IDs such as
``LNK-3``) and ends with one :class:`Verdict`. ``stalled`` is a verdict of its own: the
host-stall monitor (:mod:`valter.stall`) saw this machine pause during the exchange the
check judges, so it can neither pass nor fail it. Exit codes (protocols/conformance.md):
0 every required check passed; 1 a required check failed; 3 none failed but at least one
could not be judged because the machine stalled (or was not run).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from enum import Enum
from xml.etree import ElementTree as ET

EXIT_PASS, EXIT_FAIL, EXIT_USAGE, EXIT_INCONCLUSIVE = 0, 1, 2, 3


class Verdict(Enum):
    PASS = "pass"
    FAIL = "fail"
    STALLED = "stalled"  # the host stalled during the exchange: no judgement
    NOT_RUN = "not-run"  # the run never reached the situation the check needs


@dataclass(slots=True)
class CheckResult:
    """One check: ``check`` a stable identifier, ``area`` link, session or timing,
    ``rule`` the spec rule ID, ``required`` whether it counts for the exit code."""

    check: str
    area: str
    rule: str
    title: str
    verdict: Verdict
    detail: str = ""
    required: bool = True
    figures: dict[str, float | int | None] = field(default_factory=dict)


@dataclass(slots=True)
class Report:
    role: str
    port: str
    baud: int
    results: list[CheckResult] = field(default_factory=list)
    figures: dict[str, object] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # what may explain the verdicts

    def add(self, result: CheckResult) -> CheckResult:
        self.results.append(result)
        return result

    def failures(self) -> list[CheckResult]:
        return [r for r in self.results if r.required and r.verdict is Verdict.FAIL]

    def exit_code(self) -> int:
        if self.failures():
            return EXIT_FAIL
        open_ = [r for r in self.results if r.required and r.verdict is not Verdict.PASS]
        return EXIT_INCONCLUSIVE if open_ or not self.results else EXIT_PASS

    def counts(self) -> dict[str, int]:
        out = {v.value: 0 for v in Verdict}
        for r in self.results:
            out[r.verdict.value] += 1
        return out

    def to_json(self) -> str:
        results = []
        for r in self.results:
            item = asdict(r)
            item["verdict"] = r.verdict.value
            results.append(item)
        return json.dumps(
            {
                "role": self.role,
                "port": self.port,
                "baud": self.baud,
                "exit_code": self.exit_code(),
                "counts": self.counts(),
                "figures": self.figures,
                "notes": self.notes,
                "results": results,
            }
        )

    def table(self) -> str:
        rows = [("verdict", "rule", "area", "check", "title", "detail")]
        for r in self.results:
            mark = r.verdict.value.upper() + ("" if r.required else " (info)")
            rows.append((mark, r.rule, r.area, r.check, r.title, r.detail))
        widths = [max(len(row[i]) for row in rows) for i in range(5)]
        lines = []
        for row in rows:
            head = "  ".join(cell.ljust(w) for cell, w in zip(row[:5], widths, strict=True))
            lines.append(f"{head}  {row[5]}".rstrip())
        counts = self.counts()
        lines.append(
            f"{len(self.results)} checks: {counts['pass']} passed, {counts['fail']} failed, "
            f"{counts['stalled']} stalled (host paused), {counts['not-run']} not run"
        )
        for r in self.failures():
            lines.append(f"FAILED {r.rule} {r.check}: {r.title}: {r.detail}")
        lines += [f"NOTE: {note}" for note in self.notes]
        return "\n".join(lines)

    def junit(self) -> str:
        suite = ET.Element(
            "testsuite",
            name=f"valter-conformance-{self.role}",
            tests=str(len(self.results)),
            failures=str(len(self.failures())),
            skipped=str(
                sum(
                    r.verdict is not Verdict.PASS and r not in self.failures() for r in self.results
                )
            ),
        )
        for r in self.results:
            case = ET.SubElement(
                suite, "testcase", classname=f"{self.role}.{r.area}", name=f"{r.rule} {r.check}"
            )
            if r.verdict is Verdict.FAIL:
                kind = "failure" if r.required else "skipped"
                ET.SubElement(case, kind, message=f"{r.rule}: {r.detail}")
            elif r.verdict is not Verdict.PASS:
                ET.SubElement(case, "skipped", message=f"{r.verdict.value}: {r.detail}")
            if r.detail:
                ET.SubElement(case, "system-out").text = r.detail
        return ET.tostring(suite, encoding="unicode", xml_declaration=True)
