"""Compare two builds' results on one plan: per case, per metric, per factor.

Per case, in this order of precedence:

* ``only in BASE`` / ``only in CAND``: listed, never guessed;
* ``inconclusive``: a side has no judged run (the bench crashed, or its clock failed
  in every run: TIMING_DEGRADED and LOCKSTEP_ESCAPE are evidence neither way);
* ``flaky``: real-time runs of one build disagree on the case (`hilbench.compare.flaky`);
  never a regression or a fix;
* ``regressed``: a verdict that passed on BASE fails on CAND (pass to fail first, then
  cases already failing that fail more), or a gated metric got worse past its threshold;
* ``fixed``: every verdict that failed on BASE passes on CAND;
* ``still failing``, ``unchanged``: the rest (metric changes past a threshold are flagged
  on every case that has both sides).
"""

from __future__ import annotations

import statistics
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from hilbench.campaign.summary import FAIL, TIMING, wilson
from hilbench.compare.flaky import REALTIME, Tally, tally
from hilbench.compare.metrics import MetricChange, Settings, judge_change, metric_values
from hilbench.compare.sides import CAMPAIGN_FOLDER, CaseKey, CaseRun, Side
from hilbench.compare.stats import fisher_exact

REGRESSED, FIXED, FLAKY, INCONCLUSIVE = "regressed", "fixed", "flaky", "inconclusive"
STILL_FAILING, UNCHANGED, ONLY_BASE, ONLY_CAND = ("still failing", "unchanged", "only in BASE",
                                                  "only in CAND")
#: How cases are listed: what needs a look first.
STATUS_ORDER = (REGRESSED, FIXED, FLAKY, INCONCLUSIVE, STILL_FAILING, ONLY_BASE, ONLY_CAND,
                UNCHANGED)
#: Examples a plan-mismatch message names.
EXAMPLES = 3

#: (build fingerprint, case) -> the (clock, class) of that build's runs of the case kept
#: elsewhere (the history database).
HistoryLookup = Callable[[str, CaseKey], Sequence[tuple[str, str]]]


class PlanMismatch(ValueError):
    """The two folders are not two builds on one plan; the message says why."""


@dataclass
class CaseResult:
    """One case compared."""

    key: CaseKey
    status: str
    why: str
    base: list[CaseRun]
    cand: list[CaseRun]
    newly_failing: dict[str, str] = field(default_factory=dict)  # verdict -> CAND's detail
    newly_passing: dict[str, str] = field(default_factory=dict)  # verdict -> BASE's detail
    metrics: list[MetricChange] = field(default_factory=list)
    flaky_base: Tally | None = None
    flaky_cand: Tally | None = None
    base_passed: bool = False

    @property
    def reproduce_base(self) -> str:
        return _first_record(self.base).reproduce if _first_record(self.base) else ""

    @property
    def reproduce_cand(self) -> str:
        return _first_record(self.cand).reproduce if _first_record(self.cand) else ""

    @property
    def worse(self) -> list[MetricChange]:
        return [m for m in self.metrics if m.flag == "worse"]

    def as_dict(self) -> dict[str, Any]:
        return {"case": self.key.as_dict(), "label": self.key.label(), "status": self.status,
                "why": self.why, "newly_failing": self.newly_failing,
                "newly_passing": self.newly_passing,
                "metrics": [m.__dict__ for m in self.metrics],
                "flaky_base": self.flaky_base.__dict__ if self.flaky_base else None,
                "flaky_cand": self.flaky_cand.__dict__ if self.flaky_cand else None,
                "base_runs": [r.run_key for r in self.base],
                "cand_runs": [r.run_key for r in self.cand],
                "reproduce_base": self.reproduce_base, "reproduce_cand": self.reproduce_cand}


@dataclass
class FactorRow:
    """One factor level's failure rates on both sides and the exact test of the difference."""

    factor: str
    level: str
    base_failed: int
    base_runs: int
    cand_failed: int
    cand_runs: int
    base_ci: tuple[float, float]
    cand_ci: tuple[float, float]
    p_value: float
    significant: bool

    @property
    def base_rate(self) -> float:
        return self.base_failed / self.base_runs if self.base_runs else 0.0

    @property
    def cand_rate(self) -> float:
        return self.cand_failed / self.cand_runs if self.cand_runs else 0.0

    @property
    def direction(self) -> str:
        """"worse" when CAND fails more often, "better" when less, "" when alike."""
        if self.cand_rate > self.base_rate:
            return "worse"
        return "better" if self.cand_rate < self.base_rate else ""

    def as_dict(self) -> dict[str, Any]:
        return {**self.__dict__, "base_rate": self.base_rate, "cand_rate": self.cand_rate,
                "direction": self.direction}


@dataclass
class Comparison:
    """The whole comparison: sides, settings, cases in listing order, factor rows."""

    base: Side
    cand: Side
    settings: Settings
    cases: list[CaseResult]
    factors: list[FactorRow]
    same_build: bool
    history_note: str = ""

    @property
    def counts(self) -> dict[str, int]:
        c = Counter(r.status for r in self.cases)
        return {s: c.get(s, 0) for s in STATUS_ORDER}

    @property
    def regressed(self) -> bool:
        return any(r.status == REGRESSED for r in self.cases)

    def of(self, status: str) -> list[CaseResult]:
        return [r for r in self.cases if r.status == status]

    def as_dict(self) -> dict[str, Any]:
        def side(s: Side) -> dict[str, Any]:
            return {"path": str(s.path), "kind": s.kind, "name": s.name, "runs": len(s.runs),
                    "clocks": sorted(s.clocks),
                    "builds": [{"name": b.name, "binary_sha256": b.binary_sha256,
                                "options": b.options, "fingerprint": fp,
                                "controller": b.controller} for fp, b in s.builds.items()]}

        return {"version": 1, "base": side(self.base), "cand": side(self.cand),
                "same_build": self.same_build, "settings": self.settings.as_dict(),
                "counts": self.counts, "regressed": self.regressed,
                "history": self.history_note,
                "cases": [r.as_dict() for r in self.cases],
                "factors": [f.as_dict() for f in self.factors]}


def _first_record(runs: Sequence[CaseRun]) -> CaseRun | None:
    return next((r for r in runs if r.record is not None and r.decisive), None) or next(
        (r for r in runs if r.record is not None), None)


def _examples(keys: Iterable[CaseKey]) -> str:
    keys = sorted(keys)
    shown = "; ".join(k.label() for k in keys[:EXAMPLES])
    return shown + (f"; and {len(keys) - EXAMPLES} more" if len(keys) > EXAMPLES else "")


def check_plans(base: Side, cand: Side) -> None:
    """Raise PlanMismatch unless BASE and CAND are two builds on the same plan."""
    if base.kind != cand.kind:
        raise PlanMismatch(f"BASE {base.path} is a {base.kind} and CAND {cand.path} a "
                           f"{cand.kind}: compare two run folders or two campaign folders")
    for label, side in (("BASE", base), ("CAND", cand)):
        if not side.runs:
            raise PlanMismatch(f"{label} {side.path} has no finished runs to compare")
    if base.kind == CAMPAIGN_FOLDER:
        if base.name != cand.name:
            raise PlanMismatch(f"BASE is campaign {base.name!r} and CAND campaign "
                               f"{cand.name!r}: different plans (compare runs of one "
                               f"campaign file by two builds)")
        b, c = Counter(base.planned), Counter(cand.planned)
        if b != c:
            only_b, only_c = list((b - c).elements()), list((c - b).elements())
            raise PlanMismatch(
                f"campaign {base.name!r} planned different runs in the two folders (the "
                f"campaign file changed between them): {len(only_b)} planned only in BASE "
                f"({_examples(only_b) or 'none'}), {len(only_c)} only in CAND "
                f"({_examples(only_c) or 'none'})")
    elif not set(base.planned) & set(cand.planned):
        raise PlanMismatch(f"no case in common: BASE ran {_examples(set(base.planned))}; CAND "
                           f"ran {_examples(set(cand.planned))} (different plans: run the same "
                           f"scenarios and seeds with both builds)")
    bc, cc = base.clocks, cand.clocks
    if bc and cc and bc != cc:
        raise PlanMismatch(f"BASE ran on the {'/'.join(sorted(bc))} clock and CAND on "
                           f"{'/'.join(sorted(cc))}: compare runs of one clock (lockstep runs "
                           f"are exact, real-time ones are not)")


def _median(values: Iterable[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


def _metric_changes(settings: Settings, base: list[CaseRun], cand: list[CaseRun]
                    ) -> list[MetricChange]:
    bv = [metric_values(r.record) for r in base if r.record is not None and r.decisive]
    cv = [metric_values(r.record) for r in cand if r.record is not None and r.decisive]
    return [judge_change(m, _median(v[m.name] for v in bv), _median(v[m.name] for v in cv))
            for m in settings.metrics]


def _failed_union(runs: list[CaseRun]) -> dict[str, str]:
    out: dict[str, str] = {}
    for r in runs:
        if r.decisive:
            for name, detail in r.failed_verdicts.items():
                out.setdefault(name, detail)
    return out


def _unjudged_why(label: str, runs: list[CaseRun]) -> str:
    kinds = Counter(r.cls for r in runs)
    clock_failed = "bench clock failed (TIMING_DEGRADED or LOCKSTEP_ESCAPE)"
    parts = [f"{n} {clock_failed if c == TIMING else c}" for c, n in sorted(kinds.items())]
    return f"{label}: no judged run ({', '.join(parts)})"


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def _case(key: CaseKey, base: list[CaseRun], cand: list[CaseRun], settings: Settings,
          history: HistoryLookup | None) -> CaseResult:
    changes = _metric_changes(settings, base, cand)
    res = CaseResult(key, UNCHANGED, "", base, cand, metrics=changes)
    b_judged = [r for r in base if r.decisive]
    c_judged = [r for r in cand if r.decisive]
    res.base_passed = bool(b_judged) and all(r.cls != FAIL for r in b_judged)
    lockstep = all(r.clock != REALTIME for r in base + cand if r.record is not None)

    # Flakiness: the real-time runs of each build, here and in the history.
    b_builds = {r.build for r in base if r.build}
    c_builds = {r.build for r in cand if r.build}
    same = len(b_builds) == 1 and b_builds == c_builds

    def seen_elsewhere(builds: set[str]) -> list[tuple[str, str]]:
        if history is None:
            return []
        return [o for b in sorted(builds) for o in history(b, key)]

    b_obs = [(r.clock, r.cls) for r in base] + seen_elsewhere(b_builds)
    c_obs = [(r.clock, r.cls) for r in cand] + ([] if same else seen_elsewhere(c_builds))
    if same:
        pooled = tally(b_obs + c_obs)
        res.flaky_base = res.flaky_cand = pooled
    else:
        res.flaky_base, res.flaky_cand = tally(b_obs), tally(c_obs)

    if not b_judged or not c_judged:
        res.status = INCONCLUSIVE
        res.why = "; ".join(_unjudged_why(lbl, runs) for lbl, runs, ok in
                            (("BASE", base, b_judged), ("CAND", cand, c_judged)) if not ok)
        return res
    if res.flaky_base.flaky or res.flaky_cand.flaky:
        res.status = FLAKY
        res.why = (f"the same build {res.flaky_base.text()}" if same else
                   f"BASE {res.flaky_base.text()}; CAND {res.flaky_cand.text()}")
        return res
    fb, fc = _failed_union(b_judged), _failed_union(c_judged)
    res.newly_failing = {n: d for n, d in fc.items() if n not in fb}
    res.newly_passing = {n: d for n, d in fb.items() if n not in fc}
    gated = [m for m in changes if m.gated]
    same_note = (" (the same build in lockstep, where runs are exact: the bench or the plan "
                 "changed, not chance)") if same and lockstep else ""
    if res.newly_failing:
        res.status = REGRESSED
        what = "pass to fail" if not fb else "fails more"
        res.why = f"{what}: {', '.join(res.newly_failing)}{same_note}"
    elif gated:
        res.status = REGRESSED
        res.why = "; ".join(
            f"{settings.metric(m.name).label} {_fmt(abs(m.delta or 0))} "
            f"{settings.metric(m.name).unit} {'lower' if (m.delta or 0) < 0 else 'higher'} "
            f"(gate: {_fmt(settings.metric(m.name).threshold)})" for m in gated) + same_note
    elif res.newly_passing and not fc:
        res.status = FIXED
        res.why = f"fail to pass: {', '.join(res.newly_passing)}"
    elif fc:
        res.status = STILL_FAILING
        res.why = f"failing on both: {', '.join(fc)}" + (
            f"; no longer failing: {', '.join(res.newly_passing)}" if res.newly_passing else "")
    else:
        res.status = UNCHANGED
        res.why = "passes on both"
    return res


def _order(r: CaseResult) -> tuple:
    # Regressions: pass to fail first, then failing cases that fail more, then metric gates.
    sub = 0
    if r.status == REGRESSED:
        sub = 0 if (r.newly_failing and r.base_passed) else (1 if r.newly_failing else 2)
    elif r.status == UNCHANGED:
        sub = 0 if r.worse else 1  # cases with a worse metric first
    return STATUS_ORDER.index(r.status), sub, r.key


def _factor_rows(base: Side, cand: Side, alpha: float) -> list[FactorRow]:
    counts: dict[tuple[str, str], list[int]] = {}

    def add(runs: list[CaseRun], offset: int) -> None:
        for r in runs:
            if not r.judged:  # the campaign summary's rule, so the rates match its page
                continue
            for factor, level in (("all", "all"), *r.factors.items()):
                c = counts.setdefault((factor, level), [0, 0, 0, 0])
                c[offset] += r.cls == FAIL
                c[offset + 1] += 1

    add(base.runs, 0)
    add(cand.runs, 2)
    order = ("all", "scenario", "driver", "fault", "target", "seed")
    rows = []
    for (factor, level), (bf, bn, cf, cn) in sorted(counts.items(), key=lambda kv: (
            order.index(kv[0][0]) if kv[0][0] in order else len(order), kv[0][0],
            _level_key(kv[0][1]))):
        p = fisher_exact(cf, cn - cf, bf, bn - bf) if bn and cn else 1.0
        rows.append(FactorRow(factor, level, bf, bn, cf, cn, wilson(bf, bn), wilson(cf, cn),
                              p, bool(bn and cn) and p < alpha))
    return rows


def _level_key(level: str) -> tuple:
    try:
        return (0, float(level), "")
    except ValueError:
        return (1, 0.0, level)


def compare(base: Side, cand: Side, settings: Settings | None = None,
            history: HistoryLookup | None = None, history_note: str = "") -> Comparison:
    """Compare CAND against BASE; PlanMismatch when they are not on one plan."""
    settings = settings or Settings()
    check_plans(base, cand)
    b_cases, c_cases = base.by_case(), cand.by_case()
    results = [_case(k, b_cases[k], c_cases[k], settings, history)
               for k in b_cases.keys() & c_cases.keys()]
    for k in b_cases.keys() - c_cases.keys():
        results.append(CaseResult(k, ONLY_BASE, "no run of this case in CAND",
                                  b_cases[k], []))
    for k in c_cases.keys() - b_cases.keys():
        results.append(CaseResult(k, ONLY_CAND, "no run of this case in BASE", [],
                                  c_cases[k]))
    results.sort(key=_order)
    same = len(base.builds) == 1 and base.builds.keys() == cand.builds.keys()
    return Comparison(base, cand, settings, results, _factor_rows(base, cand, settings.alpha),
                      same, history_note)

