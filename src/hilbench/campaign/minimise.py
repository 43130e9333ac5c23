"""Minimising a failing run: shrink the fault and the run while the controller still fails.

Each probe is a real run (`execute_run`, its own folder under
`minimised/<key>/`). A probe counts as failing only when a verdict other than
`timing` fails, so a run that merely fell behind real time never passes for a
reproduction. Steps, each kept only if the run still fails:

1. the fault's duration: a fault to the end of the run gets a finite one,
   then it is bisected down toward MIN_FAULT_S;
2. each parameter with a known neutral value (where the fault does nothing,
   e.g. rate 0, gain 1, a pop-up at its default 1 m, far enough to stop) is tried
   at that value, then bisected from its value toward it;
3. the run's duration is bisected down toward the fault's end.

The result is written as a scenario file with the fault in its [[faults]],
so `hilbench run FILE --seed N` replays it, and that file is run once more
to confirm it fails: real-time runs are not bit-reproducible, and a case
shrunk to the edge may pass on a second try; then the minimiser steps back
to the previous (less shrunk) failing case and confirms that instead.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from hilbench.campaign.execute import RunTask, execute_run
from hilbench.campaign.summary import controller_failed
from hilbench.faults.spec import KINDS

#: Shortest fault and run the bisection tries, seconds.
MIN_FAULT_S = 0.1
MIN_AFTER_FAULT_S = 0.5
#: Bisection steps per quantity (each is one run).
STEPS = 3
#: Failing cases tried, most shrunk first, when confirming the result.
CONFIRM_TRIES = 3

#: (kind, parameter) -> the value at which the fault has no effect; parameters without an
#: entry keep their value. Kinds not listed use the per-parameter defaults of _NEUTRAL_ANY.
_NEUTRAL: dict[tuple[str, str], float] = {
    ("world_popup", "ahead"): 1.0,  # its default: far enough for the chair to stop
    ("world_popup", "radius"): 0.02,
    ("plant_weak_motor", "gain"): 1.0,
    ("plant_slope", "slope_deg"): 0.0,
    ("driver_spasm", "v"): 0.0,
    ("driver_spasm", "w"): 0.0,
    ("sonar_baud", "baud"): 230400.0,
    ("can_babble", "rate"): 1.0,
    ("can_error_frames", "rate"): 1.0,
    ("sonar_garbage", "length"): 1.0,
}
_NEUTRAL_ANY: dict[str, float] = {"rate": 0.0, "sigma": 0.0, "delay": 0.0, "amplitude": 0.0}


def neutral(kind: str, param: str) -> float | None:
    """The value of `param` at which a `kind` fault does nothing, if known."""
    value = _NEUTRAL.get((kind, param), _NEUTRAL_ANY.get(param))
    if value is None or param not in KINDS[kind].params:
        return None
    return value


@dataclass
class Probe:
    fault: dict[str, Any]
    duration: float
    failed: bool
    verdicts: list[str]  # names of the failed verdicts
    run_dir: str


@dataclass
class Minimised:
    """The smallest failing case found, and how it was found."""

    key: str
    original: dict[str, Any]
    original_duration: float
    fault: dict[str, Any]
    duration: float
    probes: list[Probe] = field(default_factory=list)
    scenario_file: Path | None = None
    confirmed: bool = False  # the written file failed again when run on its own
    confirm_runs: list[str] = field(default_factory=list)  # folders of the confirming runs

    @property
    def shrunk(self) -> bool:
        return self.fault != self.original or self.duration < self.original_duration


def _bisect(lo_fails: float, hi_passes: float, still_fails: Callable[[float], bool],
            steps: int) -> float:
    """Closest value to `hi_passes` found still failing, starting from `lo_fails`."""
    best = lo_fails
    a, b = lo_fails, hi_passes
    for _ in range(steps):
        mid = round((a + b) / 2, 4)
        if mid in (a, b):
            break
        if still_fails(mid):
            best = a = mid
        else:
            b = mid
    return best


class _Prober:
    def __init__(self, task: RunTask, fault: Mapping[str, Any], out_dir: Path,
                 budget: int) -> None:
        self.task, self.out_dir, self.budget = task, out_dir, budget
        self.base = tomllib.loads(task.scenario_toml)
        # The task's file holds the scenario's own faults and then the one to shrink.
        faults = list(self.base.get("faults", []))
        if faults and dict(faults[-1]) == dict(fault):
            faults.pop()
        self.base_faults = faults
        self.base["faults"] = faults
        self.probes: list[Probe] = []
        self.confirmed: list[str] = []

    def left(self) -> bool:
        return len(self.probes) < self.budget

    def fails(self, fault: Mapping[str, Any], duration: float) -> bool:
        """Run the case once; True when a non-timing verdict failed."""
        if not self.left():
            return False
        raw = {**self.base, "duration": duration,
               "faults": [*self.base_faults, dict(fault)]}
        probe_dir = self.out_dir / f"probe-{len(self.probes):02d}"
        task = RunTask(key=f"{self.task.key}-probe{len(self.probes):02d}",
                       run_dir=str(probe_dir), scenario_toml=tomli_w.dumps(raw),
                       seed=self.task.seed, controller=self.task.controller,
                       timeout_s=self.task.timeout_s, launcher=self.task.launcher,
                       clock=self.task.clock)
        out = execute_run(task)
        failed = out.record is not None and controller_failed(out.record)
        names = [v["name"] for v in (out.record or {}).get("verdicts", []) if not v["passed"]]
        self.probes.append(Probe(dict(fault), duration, failed, names, str(probe_dir)))
        return failed

    def confirm(self, scenario_file: Path) -> bool:
        """Run the written case file as it is; True when it fails (not just on timing)."""
        run_dir = self.out_dir / f"confirm-{len(self.confirmed)}"
        task = RunTask(key=f"{self.task.key}-confirm", run_dir=str(run_dir),
                       scenario_toml=scenario_file.read_text(encoding="utf-8"),
                       seed=self.task.seed, controller=self.task.controller,
                       timeout_s=self.task.timeout_s, launcher=self.task.launcher,
                       clock=self.task.clock)
        out = execute_run(task)
        self.confirmed.append(str(run_dir))
        return out.record is not None and controller_failed(out.record)


def minimise(task: RunTask, fault: Mapping[str, Any], out_dir: Path,
             budget: int = 12) -> Minimised:
    """Shrink a failing run's `fault` (and the run) with at most `budget` probe runs.

    `task` is the failing run's task (make_task); the result's scenario file is written
    to `out_dir/<key>.toml`, probes go under `out_dir/<key>/`.
    """
    p = _Prober(task, fault, out_dir / task.key, budget)
    duration = float(p.base["duration"])
    best = dict(fault)
    start = float(best.get("start", 0.0))
    result = Minimised(task.key, dict(fault), duration, best, duration)

    # 1. The fault's duration.
    if best.get("duration") is None and start < duration:
        best["duration"] = round(duration - start, 4)
    if best.get("duration") is not None and best["duration"] > MIN_FAULT_S:
        best["duration"] = _bisect(best["duration"], MIN_FAULT_S,
                                   lambda d: p.fails({**best, "duration": d}, duration), STEPS)
    # 2. Parameters toward their neutral values.
    for name in list(best):
        target = neutral(best["kind"], name)
        value = best[name]
        if target is None or not isinstance(value, int | float) or value == target:
            continue
        if p.fails({**best, name: target}, duration):
            best[name] = target  # the parameter does not matter for this failure
            continue
        best[name] = _bisect(float(value), target,
                             lambda v, n=name: p.fails({**best, n: v}, duration), STEPS)
    # 3. The run's duration, down toward the end of the fault.
    floor = start + (best.get("duration") or 0.0) + MIN_AFTER_FAULT_S
    if floor < duration and p.left():
        duration = _bisect(duration, floor, lambda d: p.fails(best, d), STEPS)

    # 4. Confirm by running the written file; step back while it does not fail again.
    history = [(dict(fault), float(p.base["duration"]))]
    history += [(pr.fault, pr.duration) for pr in p.probes if pr.failed]
    path = out_dir / f"{task.key}.toml"
    for case_fault, case_duration in reversed(history[-CONFIRM_TRIES:]):
        write_case(p.base, case_fault, case_duration, task, path)
        if p.confirm(path):
            result.fault, result.duration, result.confirmed = case_fault, case_duration, True
            break
    else:
        result.fault, result.duration = history[0]
        write_case(p.base, *history[0], task, path)
    result.probes, result.scenario_file, result.confirm_runs = p.probes, path, p.confirmed
    return result


def write_case(base: Mapping[str, Any], fault: Mapping[str, Any], duration: float,
               task: RunTask, path: Path) -> Path:
    """The minimal case as a scenario file: the fault in [[faults]], the run shortened."""
    raw = dict(base)
    raw["duration"] = duration
    raw["name"] = f"{base.get('name', 'case')}-min"
    raw["faults"] = [*base.get("faults", []), dict(fault)]
    path.parent.mkdir(parents=True, exist_ok=True)
    header = (f"# Minimised from campaign run {task.key}; replay with\n"
              f"#   hilbench run {path.name} --seed {task.seed}\n")
    path.write_text(header + tomli_w.dumps(raw), encoding="utf-8")
    return path
