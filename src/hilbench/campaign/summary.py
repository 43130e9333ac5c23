"""The morning summary: failure rate per factor (Wilson intervals), coverage, failing runs.

Every finished run falls in one class:

* ``pass``: every verdict passed;
* ``fail``: a verdict other than `timing` failed: the controller (or the
  physics) failed, whatever the timing;
* ``timing``: only the `timing` verdict failed (TIMING_DEGRADED): the bench
  fell behind real time, the controller's verdicts passed but the figures are
  not to be trusted; kept apart from controller failures;
* ``crashed``: the bench crashed twice on the run; there is no record.

Failure rates are over judged runs (pass + fail + timing); timing and
crashed counts are shown beside them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from hilbench.campaign.store import FinalRun, PlanRow
from hilbench.reports.results import reproduce_command

PASS, FAIL, TIMING, CRASHED = "pass", "fail", "timing", "crashed"
TIMING_VERDICT = "timing"
FACTORS = ("scenario", "driver", "fault", "target", "seed")
#: Two-sided 95 % normal quantile for the Wilson interval.
Z95 = 1.959963984540054


def wilson(failures: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (0, 1) when n is 0."""
    if n == 0:
        return 0.0, 1.0
    p = failures / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def classify(run: FinalRun) -> str:
    """The class of a finished run (module docstring)."""
    return record_class(run.record)


def record_class(record: Mapping[str, Any] | None) -> str:
    """The class of one results.json record (None: the bench crashed, no record)."""
    if record is None:
        return CRASHED
    failed = [v["name"] for v in record["verdicts"] if not v["passed"]]
    if not failed:
        return PASS
    return TIMING if all(n == TIMING_VERDICT for n in failed) else FAIL


def controller_failed(record: Mapping[str, Any]) -> bool:
    """True when a verdict other than `timing` failed."""
    return any(not v["passed"] and v["name"] != TIMING_VERDICT for v in record["verdicts"])


@dataclass
class Rate:
    """Counts and the failure rate of one factor level."""

    factor: str
    level: str
    runs: int = 0
    passed: int = 0
    failed: int = 0
    timing: int = 0
    crashed: int = 0
    rate: float = 0.0
    ci_low: float = 0.0
    ci_high: float = 1.0

    def add(self, cls: str) -> None:
        self.runs += 1
        if cls == PASS:
            self.passed += 1
        elif cls == FAIL:
            self.failed += 1
        elif cls == TIMING:
            self.timing += 1
        else:
            self.crashed += 1

    def close(self) -> None:
        judged = self.passed + self.failed + self.timing
        self.rate = self.failed / judged if judged else 0.0
        self.ci_low, self.ci_high = wilson(self.failed, judged)


@dataclass
class Cell:
    """One cell of the coverage matrix (fault kind x scenario x driver)."""

    fault: str
    scenario: str
    driver: str
    planned: int = 0
    finished: int = 0
    exercised: int = 0  # runs whose fault oracle saw the fault take effect
    failed: int = 0


@dataclass
class FailingRun:
    key: str
    cls: str
    factors: dict[str, Any]
    verdicts: list[dict[str, Any]]  # the failed ones (name, detail)
    reproduce: str
    run_dir: str
    fault_arg: str = ""  # the injected fault in --fault form ("" for none)


@dataclass
class Summary:
    name: str
    planned: int
    finished: int
    counts: dict[str, int]
    overall: Rate
    rates: list[Rate]
    coverage: list[Cell]
    failing: list[FailingRun]
    crashed: list[dict[str, Any]]
    overhead: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _exercised(record: Mapping[str, Any] | None) -> bool:
    if record is None:
        return False
    return any(v["name"].startswith("fault") and (v.get("data") or {}).get("exercised")
               for v in record["verdicts"])


def summarise(name: str, plan: Iterable[PlanRow], finished: Iterable[FinalRun]) -> Summary:
    """The campaign's summary from its store's plan and finished runs."""
    plan = list(plan)
    by_key = {r.key: r for r in plan}
    runs = [r for r in finished if r.key in by_key]
    overall = Rate("all", "all")
    rates: dict[tuple[str, str], Rate] = {}
    cells: dict[tuple[str, str, str], Cell] = {}
    for p in plan:
        f = p.factors
        k = (f["fault"] if not p.fault else p.fault["kind"], f["scenario"], f["driver"])
        cells.setdefault(k, Cell(*k)).planned += 1
    failing: list[FailingRun] = []
    crashed: list[dict[str, Any]] = []
    counts = {PASS: 0, FAIL: 0, TIMING: 0, CRASHED: 0}
    for run in runs:
        p = by_key[run.key]
        cls = classify(run)
        counts[cls] += 1
        overall.add(cls)
        for factor, level in p.factors.items():  # FACTORS, then "<fault>.<field>" ones
            rates.setdefault((factor, str(level)), Rate(factor, str(level))).add(cls)
        cell = cells[(p.factors["fault"] if not p.fault else p.fault["kind"],
                      p.factors["scenario"], p.factors["driver"])]
        cell.finished += 1
        cell.exercised += _exercised(run.record)
        cell.failed += cls == FAIL
        if cls in (FAIL, TIMING) and run.record is not None:
            failing.append(FailingRun(
                run.key, cls, p.factors,
                [{"name": v["name"], "detail": v["detail"]} for v in run.record["verdicts"]
                 if not v["passed"]],
                reproduce_command(run.record), run.record.get("run_dir", ""),
                " ".join(p.fault_args)))
        elif cls == CRASHED:
            crashed.append({"key": run.key, "factors": p.factors, "attempts": run.attempts,
                            "error": run.outcome.get("error", "")[:2000]})
    for r in [overall, *rates.values()]:
        r.close()
    ordered = sorted(rates.values(), key=lambda r: (
        FACTORS.index(r.factor) if r.factor in FACTORS else len(FACTORS), r.factor, r.level))
    failing.sort(key=lambda f: (f.cls != FAIL, by_key[f.key].index))
    return Summary(name, len(plan), len(runs), counts, overall, ordered,
                   sorted(cells.values(), key=lambda c: (c.fault, c.scenario, c.driver)),
                   failing, crashed, _overhead(runs))


def _overhead(runs: list[FinalRun]) -> dict[str, float]:
    """Per-run cost of the machinery: the attempt's time minus the run's own wall time."""
    extra = [r.outcome["elapsed_s"] - r.record["wall_s"] for r in runs
             if r.record is not None and r.outcome.get("elapsed_s")]
    if not extra:
        return {}
    extra.sort()
    return {"runs": len(extra), "mean_s": round(sum(extra) / len(extra), 3),
            "median_s": round(extra[len(extra) // 2], 3), "max_s": round(extra[-1], 3)}
