"""`hilbench perf soak --minutes N`: back-to-back lockstep runs of every built-in scenario,
over and over, for N minutes, in this one process -- as a long campaign worker or a CI
machine runs them. After every run the bench's own footprint is sampled: resident memory,
open descriptors, threads, child processes (and zombies among them), and the transient
cgroups of DUTs. They must stay flat: anything that grows with the number of runs is a
leak that a long campaign would hit.

Prints a line per sample interval, then the first and the last samples side by side, the
growth per 100 runs (least squares over the samples after the warm-up: the first pass, or
the first third of the runs), and the runs done.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from hilbench.containment.cgroups import GROUP_PREFIX, find_mounts
from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.runner import RunOptions, run_scenario
from hilbench.scenario import builtin_scenarios, load_scenario

#: Print a progress line this often (seconds of wall time).
PRINT_EVERY_S = 60.0
_PAGE = os.sysconf("SC_PAGE_SIZE")


@dataclass
class Sample:
    """The bench process's footprint after `runs` runs."""

    runs: int
    wall_s: float
    rss_mb: float
    open_files: int
    threads: int
    children: int
    zombies: int
    cgroups: int


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            out += [int(c) for c in Path(f"/proc/{pid}/task/{tid}/children").read_text().split()]
        except OSError:
            continue
    return out


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except (OSError, IndexError):
        return "?"


def _cgroups() -> int:
    count = 0
    for mount in find_mounts():
        if mount is not None and mount.own.is_dir():
            count += sum(1 for p in mount.own.iterdir()
                         if p.name.startswith(f"{GROUP_PREFIX}{os.getpid()}-"))
    return count


def sample(runs: int, t0: float) -> Sample:
    """The footprint of this process now."""
    me = os.getpid()
    kids = _children(me)
    rss = int(Path("/proc/self/statm").read_text().split()[1]) * _PAGE / 2**20
    return Sample(runs=runs, wall_s=round(time.monotonic() - t0, 1), rss_mb=round(rss, 1),
                  open_files=len(os.listdir("/proc/self/fd")),
                  threads=len(os.listdir("/proc/self/task")), children=len(kids),
                  zombies=sum(1 for k in kids if _state(k) == "Z"), cgroups=_cgroups())


def slope_per_100_runs(samples: list[Sample], field: str) -> float:
    """Least-squares growth of `field` per 100 runs."""
    if len(samples) < 3:
        return 0.0
    xs = [s.runs for s in samples]
    ys = [float(getattr(s, field)) for s in samples]
    return 100 * statistics.linear_regression(xs, ys).slope


def soak(minutes: float, out: Path, print_every_s: float = PRINT_EVERY_S) -> dict:
    """Run the built-in scenarios back to back for `minutes`; returns the figures."""
    scenarios = [load_scenario(p) for p in builtin_scenarios()]
    t0 = time.monotonic()
    deadline = t0 + 60 * minutes
    samples = [sample(0, t0)]
    runs = failed = passes = 0
    first_pass_end = None
    last_print = t0
    verdicts_first: dict[str, bool] = {}
    changed: set[str] = set()
    print(f"soak: {len(scenarios)} built-in scenarios in lockstep, back to back, for "
          f"{minutes:g} min", flush=True)
    print(f"{'wall s':>8} {'runs':>6} {'RSS MiB':>8} {'fds':>5} {'threads':>7} "
          f"{'children':>8} {'zombies':>7} {'cgroups':>7}", flush=True)
    while True:
        for scenario in scenarios:
            result = run_scenario(scenario, RunOptions(controller=REFERENCE_DUT, out_dir=out,
                                                       clock="lockstep"))
            shutil.rmtree(result.run_dir, ignore_errors=True)  # the disk stays flat too
            runs += 1
            failed += not result.passed
            if passes == 0:
                verdicts_first[scenario.name] = result.passed
            elif verdicts_first.get(scenario.name) != result.passed:
                changed.add(scenario.name)
            samples.append(sample(runs, t0))
            now = time.monotonic()
            if now - last_print >= print_every_s:
                _print(samples[-1])
                last_print = now
            if now >= deadline:
                break
        else:
            passes += 1
            first_pass_end = first_pass_end or runs
            continue
        break
    wall = time.monotonic() - t0
    # Warm-up (caches, lazily loaded libraries): the first pass over the set, or the first
    # third of the runs when there was no second pass.
    warm = first_pass_end if passes >= 2 else runs // 3
    steady = [s for s in samples if s.runs >= warm]
    figures = {
        "minutes": round(wall / 60, 2), "runs": runs, "full_passes": passes,
        "runs_per_minute": round(runs / (wall / 60), 1), "runs_failing_verdicts": failed,
        "verdicts_changed_between_passes": sorted(changed),
        "first": asdict(samples[0]), "after_first_pass": asdict(steady[0]),
        "last": asdict(samples[-1]),
        "max": {f: max(getattr(s, f) for s in samples)
                for f in ("rss_mb", "open_files", "threads", "children", "zombies", "cgroups")},
        "growth_per_100_runs": {f: round(slope_per_100_runs(steady, f), 3)
                                for f in ("rss_mb", "open_files", "threads", "children")},
    }
    return figures


def _print(s: Sample) -> None:
    print(f"{s.wall_s:8.0f} {s.runs:6d} {s.rss_mb:8.1f} {s.open_files:5d} {s.threads:7d} "
          f"{s.children:8d} {s.zombies:7d} {s.cgroups:7d}", flush=True)


def main(args: argparse.Namespace) -> int:
    from hilbench.errors import BadInput

    minutes = args.minutes if args.minutes is not None else 1.0
    if not 0 < minutes <= 24 * 60:
        raise BadInput(f"--minutes {minutes:g}: give a number of minutes > 0, at most a day")
    with tempfile.TemporaryDirectory(prefix="hilbench-soak-") as tmp:
        f = soak(minutes, Path(tmp))
    first, steady, last = f["first"], f["after_first_pass"], f["last"]
    print(f"\n{f['runs']} lockstep runs in {f['minutes']:g} min ({f['runs_per_minute']:g} a "
          f"minute, {f['full_passes']} full passes over the scenario set); "
          f"{f['runs_failing_verdicts']} runs with a failing verdict (fault scenarios "
          f"expect some)")
    if f["verdicts_changed_between_passes"]:
        print("verdicts that differed between passes: "
              + ", ".join(f["verdicts_changed_between_passes"]))
    print(f"{'':22}{'start':>10}{'warmed up':>14}{'end':>10}{'max':>8}{'per 100 runs':>14}")
    for field, label in (("rss_mb", "resident MiB"), ("open_files", "open files"),
                         ("threads", "threads"), ("children", "child processes"),
                         ("zombies", "zombies"), ("cgroups", "DUT cgroups")):
        growth = f["growth_per_100_runs"].get(field)
        print(f"{label:22}{first[field]:>10}{steady[field]:>14}{last[field]:>10}"
              f"{f['max'][field]:>8}{'' if growth is None else f'{growth:+.3f}':>14}")
    return 0
