"""compare-junit.xml: one test case per compared case, so a CI server lists regressions.

Regressions are failures (with both builds' reproduce commands); flaky, inconclusive and
one-sided cases are skipped with the reason; the rest pass.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from hilbench.compare.engine import (
    FLAKY,
    INCONCLUSIVE,
    ONLY_BASE,
    ONLY_CAND,
    REGRESSED,
    Comparison,
)

JUNIT_FILE = "compare-junit.xml"
SKIPPED = (FLAKY, INCONCLUSIVE, ONLY_BASE, ONLY_CAND)


def write_junit(c: Comparison, path: Path, suite: str = "hilbench.compare") -> Path:
    """Write the comparison as JUnit XML (Jenkins, GitLab and GitHub reporters read it)."""
    failures = sum(r.status == REGRESSED for r in c.cases)
    skipped = sum(r.status in SKIPPED for r in c.cases)
    root = ET.Element("testsuites", name=suite, tests=str(len(c.cases)),
                      failures=str(failures))
    ts = ET.SubElement(root, "testsuite", name=suite, tests=str(len(c.cases)),
                       failures=str(failures), errors="0", skipped=str(skipped), time="0")
    for r in c.cases:
        k = r.key
        name = f"{k.scenario}[seed={k.seed}" + (f",driver={k.driver}" if k.driver != "scenario"
                                                else "") + (f",fault={k.fault}"
                                                           if k.fault != "none" else "") + "]"
        case = ET.SubElement(ts, "testcase", classname=f"{suite}.{k.scenario}", name=name,
                             time="0")
        if r.status == REGRESSED:
            fail = ET.SubElement(case, "failure", message=f"regressed: {r.why}",
                                 type="regression")
            lines = [f"{n}: {d}" for n, d in r.newly_failing.items()]
            lines += [f"{m.name}: {m.base} -> {m.cand}" for m in r.metrics if m.flag]
            lines += [f"reproduce on BASE: {r.reproduce_base}",
                      f"reproduce on CAND: {r.reproduce_cand}"]
            fail.text = "\n".join(lines)
        elif r.status in SKIPPED:
            ET.SubElement(case, "skipped", message=f"{r.status}: {r.why}")
        out = ET.SubElement(case, "system-out")
        out.text = f"{r.status}: {r.why}"
    ET.indent(root)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path
