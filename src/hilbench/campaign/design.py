"""Designs: which runs a campaign plans (full grid, random, Latin hypercube).

A planned run is one scenario x driver x seed x (one fault with its values, or
none). The plan is a pure function of the campaign file (its `seed` drives
the random and Latin hypercube draws), and each run's key is a hash of what
the run is, so a restarted campaign, another machine or a Dask cluster all
name the same run the same way.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hilbench.campaign.spec import Campaign, CampaignError, DriverChoice, FaultFactor, Levels, Range
from hilbench.scenario import Scenario

#: The fault level of a run without an injected fault.
NO_FAULT = "none"
#: A range factor's levels in the summary: this many equal bins.
RANGE_BINS = 3


@dataclass(frozen=True)
class PlannedRun:
    """One run of the plan; `key` names it everywhere (store, folders, reports)."""

    key: str
    index: int
    scenario: Scenario
    driver: DriverChoice
    seed: int
    fault_name: str  # the [[faults]] entry's name, or NO_FAULT
    fault: Mapping[str, Any] | None  # the concrete fault table
    #: "<entry>.<field>" -> level label of each field the entry varies (ranges binned).
    fault_levels: Mapping[str, str] = field(default_factory=dict)

    def factors(self) -> dict[str, Any]:
        """The run's factor levels, for per-factor summaries."""
        return {"scenario": self.scenario.name, "driver": self.driver.name,
                "fault": self.fault_name, "seed": self.seed,
                "target": self.fault["target"] if self.fault else NO_FAULT,
                **self.fault_levels}


def level_label(levels: Levels, value: Any) -> str:
    """A value's level for the summary: itself for a list, its third of a range."""
    if isinstance(levels, Range) and levels.hi > levels.lo:
        width = (levels.hi - levels.lo) / RANGE_BINS
        i = min(int((float(value) - levels.lo) / width), RANGE_BINS - 1)
        lo, hi = levels.lo + i * width, levels.lo + (i + 1) * width
        return f"[{lo:.4g}, {hi:.4g}{']' if i == RANGE_BINS - 1 else ')'}"
    return str(value)


def _pick(levels: Levels, u: float) -> Any:
    """The level at quantile u in [0, 1): a list's entry, a range's value, or the constant."""
    if isinstance(levels, Range):
        return levels.at(u)
    if isinstance(levels, list):
        return levels[min(int(u * len(levels)), len(levels) - 1)]
    return levels


def _grid_values(levels: Levels) -> list[Any]:
    if isinstance(levels, Range):
        return levels.grid()
    if isinstance(levels, list):
        return list(levels)
    return [levels]


def _table(f: FaultFactor, values: Mapping[str, Any]) -> dict[str, Any]:
    table: dict[str, Any] = {"kind": f.kind}
    for k, v in values.items():
        table[k] = float(v) if isinstance(v, int | float) else v
    return table


def _fault_options(c: Campaign) -> list[FaultFactor | None]:
    return ([None] if c.baseline else []) + list(c.faults)


def grid_size(c: Campaign) -> int:
    """How many runs the full grid of `c` has, counted without listing them."""
    per_fault = [1 if f is None else math.prod(len(_grid_values(v)) for v in f.fields.values())
                 for f in _fault_options(c)]
    return len(c.scenarios) * len(c.drivers) * len(c.seeds) * sum(per_fault)


def _grid(c: Campaign) -> list[tuple[Scenario, DriverChoice, int, FaultFactor | None, dict]]:
    size = grid_size(c)
    if size > c.budget:  # before listing them: a grid can have more runs than memory holds
        raise CampaignError(c.path, "design.budget",
                            f"the full grid has {size} runs but the budget is {c.budget}; "
                            f"raise design.budget or use design.type = \"lhs\" or \"random\"")
    rows = []
    for f in _fault_options(c):
        if f is None:
            fault_rows: list[tuple[FaultFactor | None, dict]] = [(None, {})]
        else:
            names = list(f.fields)
            fault_rows = [(f, dict(zip(names, combo, strict=True))) for combo in
                          itertools.product(*(_grid_values(f.fields[n]) for n in names))]
        for s, d, seed, (ff, values) in itertools.product(c.scenarios, c.drivers, c.seeds,
                                                          fault_rows):
            rows.append((s, d, seed, ff, values))
    if len(rows) > c.budget:
        raise CampaignError(c.path, "design.budget",
                            f"the full grid has {len(rows)} runs but the budget is {c.budget}; "
                            f"raise design.budget or use design.type = \"lhs\" or \"random\"")
    return rows


def _sampled(c: Campaign, lhs: bool) -> list[tuple[Scenario, DriverChoice, int,
                                                    FaultFactor | None, dict]]:
    rng = np.random.default_rng(c.seed)
    n = c.budget
    options = _fault_options(c)
    width = max((len(f.fields) for f in c.faults), default=0)
    dims = 4 + width
    if lhs:
        # One stratum per run in every dimension: categorical factors come out balanced
        # (each level within one run of n/k) and every range is covered evenly.
        u = np.stack([(rng.permutation(n) + rng.random(n)) / n for _ in range(dims)], axis=1)
    else:
        u = rng.random((n, dims))
    rows = []
    for row in u:
        s = _pick(list(c.scenarios), row[0])
        d = _pick(list(c.drivers), row[1])
        seed = _pick(list(c.seeds), row[2])
        f = _pick(options, row[3])
        values = {} if f is None else {k: _pick(v, row[4 + j])
                                       for j, (k, v) in enumerate(f.fields.items())}
        rows.append((s, d, seed, f, values))
    return rows


def _key(c: Campaign, s: Scenario, d: DriverChoice, seed: int, fault: Mapping | None) -> str:
    what = {"scenario": s.name, "scenario_raw": s.raw, "driver": d.table, "seed": seed,
            "fault": fault, "duration": c.duration, "controller": c.controller}
    digest = hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()
    return f"{s.name}-s{seed}-{digest[:10]}"


def plan(c: Campaign) -> list[PlannedRun]:
    """Every run the campaign's design asks for, in a stable order with stable keys."""
    rows = _grid(c) if c.design == "grid" else _sampled(c, lhs=c.design == "lhs")
    seen: dict[str, int] = {}
    runs: list[PlannedRun] = []
    for i, (s, d, seed, f, values) in enumerate(rows):
        table = None if f is None else _table(f, values)
        key = _key(c, s, d, seed, table)
        # A sampled design may draw the same run twice; each draw is its own run.
        seen[key] = seen.get(key, 0) + 1
        if seen[key] > 1:
            key = f"{key}-{seen[key]}"
        labels = {} if f is None else {f"{f.name}.{k}": level_label(f.fields[k], values[k])
                                       for k in f.varying()}
        runs.append(PlannedRun(key=key, index=i, scenario=s, driver=d, seed=int(seed),
                               fault_name=NO_FAULT if f is None else f.name, fault=table,
                               fault_levels=labels))
    return runs


def plan_digest(runs: list[PlannedRun]) -> str:
    """A fingerprint of the plan, so a resumed campaign knows its file did not change."""
    return hashlib.sha256("\n".join(r.key for r in runs).encode()).hexdigest()[:16]


def fault_arg(table: Mapping[str, Any]) -> str:
    """A fault table in the `--fault KIND:TARGET@START+DURATION,k=v` form of `hilbench run`."""
    text = f"{table['kind']}:{table['target']}@{_num(table.get('start', 0.0))}"
    if table.get("duration") is not None:
        text += f"+{_num(table['duration'])}"
    for k, v in table.items():
        if k not in ("kind", "target", "start", "duration"):
            text += f",{k}={_num(v) if isinstance(v, int | float) else v}"
    return text


def _num(v: float) -> str:
    # repr round-trips exactly; integers stay short (4.0 -> 4).
    return str(int(v)) if float(v).is_integer() and math.isfinite(v) else repr(float(v))
