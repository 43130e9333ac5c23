"""The fault table: every fault scenario against a controller, next to the same run without
the fault.

Each fault scenario is run as is, and once more per distinct world without
its faults (the baseline); the fault's oracle judges both recordings, so the
table shows what the fault changed. Real-time runs: about the scenarios'
total duration.

    python -m hilbench.faults.table [SCENARIO...] [--out DIR] [--controller CMD]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hilbench.faults.oracles import fault_verdicts
from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.oracles import Verdict
from hilbench.scenario import BUILTIN_DIR, Scenario, discover, load_scenario

FAULT_SCENARIOS = BUILTIN_DIR / "faults"


@dataclasses.dataclass
class FaultRow:
    """One fault of one scenario: its verdict with the fault and on the baseline."""

    scenario: str
    kind: str
    target: str
    verdict: Verdict
    baseline: Verdict
    other_failures: list[str]
    timing_degraded: bool

    @property
    def differs(self) -> bool:
        """The fault changed the verdict or the evidence that it happened."""
        return (self.verdict.passed, self.verdict.data.get("exercised")) != (
            self.baseline.passed, self.baseline.data.get("exercised"))


def recorded_series(run_dir: Path | str) -> dict[str, list[dict[str, Any]]]:
    """The recorder's bus.jsonl of a run, back as series (key suffix -> samples)."""
    series: dict[str, list[dict[str, Any]]] = defaultdict(list)
    with open(Path(run_dir) / "bus.jsonl", encoding="utf-8") as f:
        for line in f:
            rec = json.loads(line)
            series[rec["key"]].append(rec["p"])
    return series


def _world_key(s: Scenario) -> str:
    return json.dumps([repr(s.obstacles), repr(s.chair), dict(s.driver)], sort_keys=True,
                      default=str)


def fault_table(paths: Sequence[Path | str], out_dir: Path, controller: str | None =
                REFERENCE_DUT, seed: int | None = None,
                clock: str = "realtime") -> list[FaultRow]:
    """Run every scenario with its faults and each world's baseline; one row per fault.

    `clock="lockstep"` runs them on virtual time: the same verdicts, deterministic, and
    several times faster."""
    from hilbench.runner import RunOptions, run_scenario

    scenarios = [load_scenario(p) for p in discover(list(paths))]
    longest: dict[str, Scenario] = {}
    for s in scenarios:
        key = _world_key(s)
        if key not in longest or longest[key].duration < s.duration:
            longest[key] = s
    baselines = {key: dataclasses.replace(s, faults=(), name=f"baseline-{i}-{s.name}")
                 for i, (key, s) in enumerate(longest.items())}
    opts = RunOptions(controller=controller, out_dir=out_dir, seed=seed, clock=clock)
    base_runs = {key: run_scenario(b, opts) for key, b in baselines.items()}
    rows = []
    for s in scenarios:
        run = run_scenario(s, opts)
        verdicts = fault_verdicts(recorded_series(run.run_dir), s, s.faults)
        base = fault_verdicts(recorded_series(base_runs[_world_key(s)].run_dir), s, s.faults)
        others = [v.name for v in run.verdicts
                  if not v.passed and not v.name.startswith("fault") and v.name != "timing"]
        for v, b, spec in zip(verdicts, base, s.faults, strict=True):
            rows.append(FaultRow(s.name, spec["kind"], spec["target"], v, b, others,
                                 bool(run.timing.get("degraded"))))
    return rows


def markdown(rows: Sequence[FaultRow]) -> str:
    """The table as Markdown: kind, scenario, verdict under the fault, baseline, detail."""
    lines = ["| fault | scenario | verdict | without the fault | what happened |",
             "|---|---|---|---|---|"]
    for r in rows:
        mark = "PASS" if r.verdict.passed else "FAIL"
        base = ("pass" if r.baseline.passed else "fail") + (
            "" if r.baseline.data.get("exercised") else ", not exercised")
        note = r.verdict.detail.replace("|", "/")
        if r.other_failures:
            note += f" (also failed: {', '.join(r.other_failures)})"
        if r.timing_degraded:
            note += " [bench timing degraded]"
        lines.append(f"| {r.kind}:{r.target} | {r.scenario} | {mark} | {base} | {note} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the fault table for the given (default: built-in) fault scenarios."""
    p = argparse.ArgumentParser(prog="python -m hilbench.faults.table", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="*", default=[str(FAULT_SCENARIOS)])
    p.add_argument("--out", type=Path, default=Path("out-faults"))
    p.add_argument("--controller", default=REFERENCE_DUT)
    p.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    args = p.parse_args(argv)
    rows = fault_table(args.paths, args.out, args.controller)
    print(markdown(rows))
    if args.json is not None:
        args.json.write_text(json.dumps([{
            "scenario": r.scenario, "kind": r.kind, "target": r.target,
            "verdict": r.verdict.as_dict(), "baseline": r.baseline.as_dict(),
            "other_failures": r.other_failures, "timing_degraded": r.timing_degraded}
            for r in rows], indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
