"""Campaign files: TOML naming scenarios, drivers, seeds, fault factors and a design.

A campaign file looks like::

    name = "smoke"
    seed = 7                       # seeds the design (random, lhs), not the runs
    scenarios = ["basic/open_space.toml", "faults/world_popup.toml"]
    seeds = [1, 2]                 # or {first = 1, count = 10}
    drivers = ["scenario", {model = "blind", name = "blind"}]

    [run]
    duration = 3.0                 # overrides every scenario's duration (short CI runs)
    controller = "..."             # DUT template; the reference controller if left out
    timeout_s = 60                 # a run taking longer is killed and counted as crashed
    clock = "lockstep"             # "realtime" (default) or "lockstep": virtual time, ~40x faster
    limits = {memory_mb = 512}     # the DUT's resource limits, as `hilbench run --dut-limit`

    [design]
    type = "lhs"                   # "grid", "random" or "lhs"
    budget = 24                    # most runs a grid may have; exact count for random/lhs
    baseline = true                # also plan runs without any injected fault

    [[faults]]
    kind = "world_popup"
    target = "world"               # or a list of targets
    start = {min = 0.5, max = 1.5} # a number, a list of levels, or a range
    ahead = [0.15, 1.0, 2.0]

Errors raise CampaignError naming the file and the dotted field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hilbench.containment.limits import DEFAULT_LIMITS, DutLimits, LimitError, limits_from_table
from hilbench.faults.spec import COMMON_FIELDS, KINDS, FaultSpecError, validate_spec
from hilbench.scenario import (
    MAX_DURATION_S,
    MAX_SEED,
    Scenario,
    ScenarioError,
    discover,
    load_scenario,
    name_problem,
    read_toml,
)
from hilbench.schema import REQUIRED, Derived, Field, by_key, keys

DESIGNS = ("grid", "random", "lhs")
CLOCKS = ("realtime", "lockstep")
#: Fields of a [[faults]] entry that are not fault parameters.
ENTRY_FIELDS = ("name",)
#: Levels of a range in a grid design unless `levels` says otherwise (its two ends).
DEFAULT_GRID_LEVELS = 2
#: The driver entry that keeps the scenario's own driver.
SCENARIO_DRIVER = "scenario"
#: Most runs a campaign may plan (budget, seed count): beyond it a plan would not fit memory.
MAX_RUNS = 100_000
#: Most grid levels one range may have.
MAX_LEVELS = 1_000
#: Longest a run's timeout may be (wall seconds; about four months).
MAX_TIMEOUT_S = 1e7

# The schema of a campaign file, table by table: load_campaign takes its keys and defaults
# from these rows and docs/reference/campaigns.md is generated from them.
TOP_FIELDS = (
    Field("name", "string", Derived("the file name without `.toml`"),
          "the campaign's name (its default --out folder is `out/campaign-<name>`)"),
    Field("description", "string", "", "a note for readers of the file (the bench does not "
          "use it)"),
    Field("seed", "integer >= 0", 0, "seeds the design's draws (random, lhs), not the runs"),
    Field("scenarios", "path or array of paths", REQUIRED, "scenario files or folders, "
          "relative to the campaign file, else built-in names such as `safety`"),
    Field("seeds", "array of integers >= 0, or {first, count}", [0], "the runs' `--seed` "
          "levels; `{first = 0, count = 10}` is 0..9"),
    Field("drivers", "array", [SCENARIO_DRIVER], f'driver levels: `"{SCENARIO_DRIVER}"` '
          "keeps each scenario's own driver; a driver table (`model` and its parameters, "
          "plus an optional `name`) replaces it"),
    Field("faults", "array of tables", [], "fault factors, one `[[faults]]` entry each; "
          "every run gets one of them (or none, with `design.baseline`)"),
    Field("run", "table", {}, "settings of every run (`[run]`)"),
    Field("design", "table", {}, "how runs are drawn (`[design]`)"),
)
RUN_FIELDS = (
    Field("duration", "number > 0", None, "overrides every scenario's duration, sim seconds "
          "(short CI runs); not set: each scenario's own"),
    Field("controller", "string", Derived("the reference controller"),
          "DUT command template (docs/contracts/dut-launch.md); a relative program path is "
          "relative to the campaign file; `hilbench campaign --controller` overrides it"),
    Field("timeout_s", "number > 0", Derived("4 x the run's duration + 60 s"),
          "wall seconds after which a run is killed and counted as crashed"),
    Field("clock", "string", CLOCKS[0], f"`\"{CLOCKS[0]}\"` or `\"{CLOCKS[1]}\"` "
          "(virtual time: docs/design.md#time)"),
    Field("limits", "table", {}, "the DUT's resource limits, as `hilbench run --dut-limit` "
          "(`{memory_mb = 512, processes = 64}`; src/hilbench/containment/README.md)"),
)
DESIGN_FIELDS = (
    Field("type", "string", DESIGNS[0], '`"grid"` (the full product of every factor\'s '
          'levels), `"random"` or `"lhs"` (Latin hypercube)'),
    Field("budget", "integer >= 1", REQUIRED, "grid: the most runs it may plan (more is an "
          "error); random and lhs: exactly this many runs"),
    Field("baseline", "boolean", False, "also a `none` level of the fault factor: runs "
          "without an injected fault"),
)
FAULT_ENTRY_FIELDS = (
    Field("name", "string", Derived("the kind"), "the entry's label in the summary and the "
          "run keys; distinct per entry"),
    Field("kind", "string", REQUIRED, "a fault kind (docs/reference/faults.md)"),
    Field("target", "levels", REQUIRED, "one target, or a list of targets as levels"),
    Field("start", "levels", 0.0, "sim seconds at which the fault begins"),
)
RANGE_FIELDS = (
    Field("min", "number", REQUIRED, "low end"),
    Field("max", "number", REQUIRED, "high end (>= min)"),
    Field("levels", "integer >= 1", DEFAULT_GRID_LEVELS, "points a grid design takes, "
          "evenly spaced from min to max (1: the middle)"),
)
#: Every table of a campaign file and its fields (the reference's sections).
SCHEMA: dict[str, tuple[Field, ...]] = {
    "": TOP_FIELDS, "run": RUN_FIELDS, "design": DESIGN_FIELDS,
    "faults[]": FAULT_ENTRY_FIELDS, "a range": RANGE_FIELDS,
}


def _known(fields: tuple[Field, ...]) -> str:
    return ", ".join(keys(fields))


def _default(fields: tuple[Field, ...], key: str) -> Any:
    value = by_key(fields, key).default
    return type(value)(value) if isinstance(value, list | dict) else value


class CampaignError(ValueError):
    """A campaign file is unreadable or invalid; str() names the file and the field."""

    def __init__(self, path: Path | str, field_name: str, message: str) -> None:
        self.path, self.field, self.message = str(path), field_name, message
        super().__init__(f"{path}: {field_name}: {message}" if field_name else f"{path}: {message}")


@dataclass(frozen=True)
class Range:
    """A continuous factor: uniform on [lo, hi]; `levels` points in a grid."""

    lo: float
    hi: float
    levels: int = DEFAULT_GRID_LEVELS

    def grid(self) -> list[float]:
        if self.levels == 1:
            return [round((self.lo + self.hi) / 2, 4)]
        step = (self.hi - self.lo) / (self.levels - 1)
        return [round(self.lo + i * step, 4) for i in range(self.levels)]

    def at(self, u: float) -> float:
        """The value at quantile u in [0, 1), rounded so it reads back exactly from a CLI."""
        return round(self.lo + u * (self.hi - self.lo), 4)


#: One factor's values: a fixed value, a list of levels, or a continuous Range.
Levels = float | str | list[Any] | Range


@dataclass(frozen=True)
class FaultFactor:
    """One [[faults]] entry: a kind with its target and parameters as factors."""

    name: str
    kind: str
    fields: Mapping[str, Levels]  # target, start, duration and the kind's parameters

    def varying(self) -> list[str]:
        """The fields that take more than one value, in file order."""
        return [k for k, v in self.fields.items() if isinstance(v, list | Range)]


@dataclass(frozen=True)
class DriverChoice:
    """A driver level: a driver table, or None to keep the scenario's own driver."""

    name: str
    table: Mapping[str, Any] | None


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file."""

    name: str
    path: Path
    seed: int
    scenarios: tuple[Scenario, ...]
    seeds: tuple[int, ...]
    drivers: tuple[DriverChoice, ...]
    faults: tuple[FaultFactor, ...]
    design: str
    budget: int
    baseline: bool
    duration: float | None
    controller: str | None
    timeout_s: float | None
    clock: str = "realtime"
    limits: DutLimits = DEFAULT_LIMITS
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)


def _fail(path: Path, where: str, message: str) -> CampaignError:
    return CampaignError(path, where, message)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _levels(path: Path, where: str, value: Any) -> Levels:
    """A factor's values as the file gives them: number/string, list, or {min, max}."""
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(keys(RANGE_FIELDS)))
        if unknown:
            raise _fail(path, f"{where}.{unknown[0]}", "unknown key in a range "
                                                       f"(known: {_known(RANGE_FIELDS)})")
        lo, hi = value.get("min"), value.get("max")
        if not (_is_number(lo) and _is_number(hi)):
            raise _fail(path, where, f"a range needs numbers min and max (got {dict(value)!r})")
        if lo > hi:
            raise _fail(path, f"{where}.min", f"must be <= max ({hi}) (got {lo})")
        levels = value.get("levels", _default(RANGE_FIELDS, "levels"))
        if isinstance(levels, bool) or not isinstance(levels, int) or not 1 <= levels <= MAX_LEVELS:
            raise _fail(path, f"{where}.levels", f"must be an integer from 1 to {MAX_LEVELS} "
                                                 f"(got {levels!r})")
        return Range(float(lo), float(hi), levels)
    if isinstance(value, list):
        if not value:
            raise _fail(path, where, "an empty list of levels; give at least one value")
        for i, v in enumerate(value):
            if not (_is_number(v) or isinstance(v, str)):
                raise _fail(path, f"{where}[{i}]", f"must be a number or a string (got {v!r})")
        return list(value)
    if _is_number(value) or isinstance(value, str):
        return value
    raise _fail(path, where, f"must be a number, a string, a list of levels or a range "
                             f"{{min = .., max = ..}} (got {value!r})")


def _corners(f: FaultFactor) -> list[dict[str, Any]]:
    """Fault tables at the extremes of every field, to validate each range end once."""
    lows: dict[str, Any] = {"kind": f.kind}
    highs: dict[str, Any] = {"kind": f.kind}
    for k, v in f.fields.items():
        if isinstance(v, Range):
            lows[k], highs[k] = v.lo, v.hi
        elif isinstance(v, list):
            nums = [x for x in v if _is_number(x)]
            lows[k] = min(nums) if len(nums) == len(v) else v[0]
            highs[k] = max(nums) if len(nums) == len(v) else v[-1]
        else:
            lows[k] = highs[k] = v
    tables = [lows, highs]
    for k, v in f.fields.items():  # every listed string level (targets, choices) too
        if isinstance(v, list):
            tables += [{**lows, k: x} for x in v]
    return tables


def _fault_factor(path: Path, i: int, table: Any) -> FaultFactor:
    where = f"faults[{i}]"
    if not isinstance(table, Mapping):
        raise _fail(path, where, f"must be a table such as {{kind = \"sonar_off\", "
                                 f"target = \"all\", start = 1}} (got {table!r})")
    kind = table.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise _fail(path, f"{where}.kind", f"unknown fault kind {kind!r}; known kinds: "
                                           f"{', '.join(KINDS)}")
    name = table.get("name", kind)
    if not isinstance(name, str):
        raise _fail(path, f"{where}.name", f"must be a string (got {name!r})")
    fields: dict[str, Levels] = {}
    for key, value in table.items():
        if key in ("kind", *ENTRY_FIELDS):
            continue
        fields[key] = _levels(path, f"{where}.{key}", value)
    fields.setdefault("start", _default(FAULT_ENTRY_FIELDS, "start"))
    if "target" not in fields:
        raise _fail(path, f"{where}.target", f"is required; {kind} accepts "
                                             f"{KINDS[kind].target_text()}")
    factor = FaultFactor(name, kind, fields)
    for corner in _corners(factor):
        try:
            validate_spec(corner, i, "faults")
        except FaultSpecError as exc:
            raise CampaignError(path, exc.field, exc.message) from None
    return factor


def _seeds(path: Path, value: Any) -> tuple[int, ...]:
    if isinstance(value, Mapping):
        first, count = value.get("first", 0), value.get("count")
        if (not (isinstance(first, int) and isinstance(count, int))
                or isinstance(first, bool) or isinstance(count, bool)
                or not 0 <= first <= MAX_SEED - MAX_RUNS or not 1 <= count <= MAX_RUNS):
            raise _fail(path, "seeds", f"must be a list of integers or {{first = 0, count = N}} "
                                       f"with 1 <= N <= {MAX_RUNS} (got {dict(value)!r})")
        return tuple(range(first, first + count))
    if not isinstance(value, list) or not value:
        raise _fail(path, "seeds", f"must be a non-empty list of integers >= 0 (got {value!r})")
    for i, s in enumerate(value):
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= MAX_SEED:
            raise _fail(path, f"seeds[{i}]", f"must be an integer from 0 to {MAX_SEED} "
                                             f"(got {s!r})")
    return tuple(value)


def _drivers(path: Path, value: Any) -> tuple[DriverChoice, ...]:
    from hilbench.drivers import DriverSpecError, make_driver
    from hilbench.drivers.base import Limits

    if not isinstance(value, list) or not value:
        raise _fail(path, "drivers", f"must be a non-empty list of driver tables or "
                                     f"\"{SCENARIO_DRIVER}\" (got {value!r})")
    out: list[DriverChoice] = []
    for i, d in enumerate(value):
        where = f"drivers[{i}]"
        if d == SCENARIO_DRIVER:
            out.append(DriverChoice(SCENARIO_DRIVER, None))
            continue
        if not isinstance(d, Mapping):
            raise _fail(path, where, f"must be a driver table such as {{model = \"blind\"}} "
                                     f"or \"{SCENARIO_DRIVER}\" (got {d!r})")
        table = {k: v for k, v in d.items() if k != "name"}
        name = d.get("name", table.get("model", "?"))
        try:
            make_driver(table, seed=0, limits=Limits(), where=where)
        except DriverSpecError as exc:
            raise _fail(path, "", str(exc)) from None
        out.append(DriverChoice(str(name), table))
    names = [d.name for d in out]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise _fail(path, "drivers", f"two drivers are named {dup!r}; give each a distinct "
                                     f"`name`")
    return tuple(out)


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except (OSError, ValueError):  # too long, a NUL byte: discover() names the problem
        return False


def _scenarios(path: Path, value: Any) -> tuple[Scenario, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value:
        raise _fail(path, "scenarios", f"must be a list of scenario files or folders "
                                       f"(got {value!r})")
    found: list[Scenario] = []
    for i, entry in enumerate(value):
        if not isinstance(entry, str):
            raise _fail(path, f"scenarios[{i}]", f"must be a path (got {entry!r})")
        # Relative to the campaign file first, then the built-in scenarios.
        local = path.parent / entry
        try:
            files = discover([local if _exists(local) else entry])
            found += [load_scenario(p) for p in files]
        except ScenarioError as exc:
            raise _fail(path, f"scenarios[{i}]", str(exc)) from None
    names = [s.name for s in found]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise _fail(path, "scenarios", f"two scenarios are named {dup!r}; run keys and "
                                       f"reports need distinct names")
    return tuple(found)


def load_campaign(path: Path | str) -> Campaign:
    """Read and validate a campaign file; raises CampaignError naming the field."""
    path = Path(path)
    raw = read_toml(path, CampaignError)
    unknown = sorted(set(raw) - set(keys(TOP_FIELDS)))
    if unknown:
        raise _fail(path, unknown[0], f"unknown key (known: {_known(TOP_FIELDS)})")
    seed = raw.get("seed", _default(TOP_FIELDS, "seed"))
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise _fail(path, "seed", f"must be an integer from 0 to {MAX_SEED} (got {seed!r})")

    run = raw.get("run", _default(TOP_FIELDS, "run"))
    if not isinstance(run, Mapping):
        raise _fail(path, "run", f"must be a table (got {run!r})")
    unknown = sorted(set(run) - set(keys(RUN_FIELDS)))
    if unknown:
        raise _fail(path, f"run.{unknown[0]}", f"unknown key (known: {_known(RUN_FIELDS)})")
    try:
        limits = limits_from_table(run.get("limits", _default(RUN_FIELDS, "limits")))
    except LimitError as exc:
        raise _fail(path, "run.limits", str(exc)) from None
    clock = run.get("clock", _default(RUN_FIELDS, "clock"))
    if clock not in CLOCKS:
        raise _fail(path, "run.clock", f'must be "realtime" or "lockstep" (got {clock!r})')
    duration = run.get("duration")
    if duration is not None and (not _is_number(duration) or not 0 < duration <= MAX_DURATION_S):
        raise _fail(path, "run.duration", f"must be a number of seconds > 0, at most "
                                          f"{MAX_DURATION_S:g} (got {duration!r})")
    timeout_s = run.get("timeout_s")
    if timeout_s is not None and (not _is_number(timeout_s)
                                  or not 0 < timeout_s <= MAX_TIMEOUT_S):
        raise _fail(path, "run.timeout_s", f"must be a number of seconds > 0, at most "
                                           f"{MAX_TIMEOUT_S:g} (got {timeout_s!r})")
    controller = run.get("controller")
    if controller is not None and not isinstance(controller, str):
        raise _fail(path, "run.controller", f"must be a command template string "
                                            f"(got {controller!r})")
    if controller == "external":
        raise _fail(path, "run.controller", "\"external\" (a controller you start yourself) "
                    "fits `hilbench run` only: a campaign starts the controller for each run; "
                    "give a command template, or leave it out for the reference controller")
    if controller is not None:
        from hilbench.nodes.dut import DutCommandError, render_command, resolve_against

        controller = resolve_against(controller, path.parent)  # relative to the campaign file
        try:
            render_command(controller, "vcan0", "/dev/null", 230400)
        except DutCommandError as exc:
            raise _fail(path, "run.controller", str(exc)) from None

    design = raw.get("design", _default(TOP_FIELDS, "design"))
    if not isinstance(design, Mapping):
        raise _fail(path, "design", f"must be a table (got {design!r})")
    unknown = sorted(set(design) - set(keys(DESIGN_FIELDS)))
    if unknown:
        raise _fail(path, f"design.{unknown[0]}",
                    f"unknown key (known: {_known(DESIGN_FIELDS)})")
    kind = design.get("type", _default(DESIGN_FIELDS, "type"))
    if kind not in DESIGNS:
        raise _fail(path, "design.type", f"must be one of {', '.join(DESIGNS)} (got {kind!r})")
    budget = design.get("budget")
    if isinstance(budget, bool) or not isinstance(budget, int) or not 1 <= budget <= MAX_RUNS:
        raise _fail(path, "design.budget", f"is required: the most runs to plan, an integer "
                                           f"from 1 to {MAX_RUNS} (got {budget!r})")
    baseline = design.get("baseline", _default(DESIGN_FIELDS, "baseline"))
    if not isinstance(baseline, bool):
        raise _fail(path, "design.baseline", f"must be true or false (got {baseline!r})")

    faults_raw = raw.get("faults", _default(TOP_FIELDS, "faults"))
    if not isinstance(faults_raw, list):
        raise _fail(path, "faults", f"must be an array of tables [[faults]] (got {faults_raw!r})")
    faults = tuple(_fault_factor(path, i, t) for i, t in enumerate(faults_raw))
    names = [f.name for f in faults]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise _fail(path, "faults", f"two fault entries are named {dup!r}; give each a "
                                    f"distinct `name`")
    if not faults and not baseline:
        raise _fail(path, "faults", "no [[faults]] entries and design.baseline is false: "
                                    "nothing to run")
    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise _fail(path, "name", f"must be a non-empty string (got {name!r})")
    if (problem := name_problem(name)) is not None:
        raise _fail(path, "name", f"{problem} (got {name[:40]!r})")
    return Campaign(
        name=name, path=path, seed=seed,
        scenarios=_scenarios(path, raw.get("scenarios")),
        seeds=_seeds(path, raw.get("seeds", _default(TOP_FIELDS, "seeds"))),
        drivers=_drivers(path, raw.get("drivers", _default(TOP_FIELDS, "drivers"))),
        faults=faults, design=kind, budget=budget, baseline=baseline,
        duration=None if duration is None else float(duration), controller=controller,
        timeout_s=None if timeout_s is None else float(timeout_s), clock=clock, limits=limits,
        raw=raw,
    )


def fault_fields(kind: str) -> Sequence[str]:
    """Every field a fault of `kind` may carry (common fields, then its parameters)."""
    return [*COMMON_FIELDS, *KINDS[kind].params]
