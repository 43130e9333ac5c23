"""junit.xml: one testcase per run, one failure per failed verdict (for CI dashboards)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hilbench.reports.results import reproduce_command


def write_junit(path: Path, records: Sequence[dict[str, Any]], suite: str = "hilbench") -> None:
    """Write a JUnit XML file that Jenkins/GitLab/GitHub test reporters read."""
    failures = sum(1 for r in records if not r["passed"])
    root = ET.Element("testsuites", name=suite, tests=str(len(records)),
                      failures=str(failures))
    ts = ET.SubElement(root, "testsuite", name=suite, tests=str(len(records)),
                       failures=str(failures), errors="0",
                       time=f"{sum(r['wall_s'] for r in records):.3f}")
    for r in records:
        case = ET.SubElement(ts, "testcase", classname=f"{suite}.{r['scenario']}",
                             name=f"{r['scenario']}[seed={r['seed']}]", time=f"{r['wall_s']:.3f}")
        for v in r["verdicts"]:
            if not v["passed"]:
                fail = ET.SubElement(case, "failure", message=f"{v['name']}: {v['detail']}",
                                     type=v["name"])
                fail.text = f"{v['detail']}\nreproduce: {reproduce_command(r)}"
        out = ET.SubElement(case, "system-out")
        out.text = "\n".join(f"{'PASS' if v['passed'] else 'FAIL'} {v['name']}: {v['detail']}"
                             for v in r["verdicts"])
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
