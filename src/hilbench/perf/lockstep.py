"""`hilbench perf lockstep`: how much faster than real time lockstep runs, and where the time goes.

Runs the six safety scenarios and the maze's first trial (all three with
`--seconds` >= 300) against the reference controller on virtual time, each
`--repeat` times (the fastest run is reported, with the median), and
prints, per scenario: simulated seconds, wall seconds of the whole run and of
its stepping loop, the speed-up (simulated seconds per wall second), and the
stepping wall time split into the bench nodes' steps, waits for quiescence (of
which: turning the CAN hub, which runs in the runner's process, waiting for the DUT,
draining the bench's CAN sockets), plus the DUT's CPU time, and what the bench's own
work alone costs: the run's wall time less its waits for the DUT, the ceiling of the
speed-up while the bench's nodes stay as they are. Last, two maze runs side by
side, as a campaign's two workers run them: each one's wall time and the runs
per second against one run at a time; the start-up every command pays (`hilbench
--help`, best of five); the whole `hilbench run maze --clock lockstep` command as a user
types it (start-up, three trials, report) against the 270 s its trials last at most, and
the safety suite's against its 140 s, each with its runs side by side (the default, one
per core) and with `--jobs 1`; how long the maze command's report.html takes to write,
with its runs read and drawn side by side as the command does and with all of them in one
process; and a lockstep campaign on one worker and on two.
Zenoh costs nothing in lockstep with a private session: local delivery is
synchronous (src/hilbench/lockstep/bus.py) and nothing is published.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import json
import multiprocessing
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.runner import RunOptions, run_scenario
from hilbench.scenario import BUILTIN_DIR, load_scenario


def measure(path: Path, out: Path) -> dict[str, float | str]:
    """One lockstep run of `path`: the figures of one table row."""
    scenario = load_scenario(path)
    wall0 = time.perf_counter()
    result = run_scenario(scenario, RunOptions(controller=REFERENCE_DUT, out_dir=out,
                                               clock="lockstep"))
    wall = time.perf_counter() - wall0
    ls = result.timing["lockstep"]
    dut_cpu = result.timing["nodes"].get("dut", {}).get("cpu_s") or 0.0
    nodes_s = sum(ls["node_s"].values())
    return {
        "scenario": scenario.name, "passed": "pass" if result.passed else "FAIL",
        "sim_s": result.sim_s, "wall_s": wall,
        "stepping_s": nodes_s + ls.get("settle_s", 0.0),
        "nodes_s": nodes_s, "settle_s": ls.get("settle_s", 0.0), "hub_s": ls.get("hub_s", 0.0),
        "drain_s": ls.get("drain_s", 0.0),
        # Waiting for the DUT to take its input and block again (spinning, then sleeping).
        "dut_wait_s": ls.get("wake_wait_s", 0.0) + ls.get("dut_wait_s", 0.0),
        "dut_cpu_s": dut_cpu,
        "settles": ls.get("settles", 0), "hub_asks": ls.get("hub_asks", 0),
        "slowest": ", ".join(f"{n} {s:.2f}" for n, s in
                             sorted(ls["node_s"].items(), key=lambda kv: -kv[1])[:3]),
    }


def _bench_own_s(row: dict[str, float | str]) -> float:
    """The run's wall time less its waits for the DUT: what the bench's own work (nodes, the
    hub it turns, CAN drains, checks, start and end) costs, whatever the DUT did."""
    return max(float(row["wall_s"]) - float(row["dut_wait_s"]), 1e-9)


def _measure_in_step(path: str, out: str, barrier: Any) -> float:
    """One run in a child process, started together with the others: its wall seconds."""
    barrier.wait()
    return float(measure(Path(path), Path(out))["wall_s"])


def side_by_side(path: Path, out: Path, runs: int = 2) -> list[float]:
    """`runs` lockstep runs of `path` at once (fresh interpreters, started together):
    the wall seconds of each. Spinning pays only on an idle machine (src/hilbench/lockstep/spin.py);
    this shows what a campaign's parallel workers get."""
    ctx = multiprocessing.get_context("spawn")  # no fork of a process with Zenoh's threads
    with ctx.Manager() as manager:
        barrier = manager.Barrier(runs)
        with concurrent.futures.ProcessPoolExecutor(runs, mp_context=ctx) as pool:
            futures = [pool.submit(_measure_in_step, str(path), str(out / f"side{k}"), barrier)
                       for k in range(runs)]
            return [f.result() for f in futures]


#: A lockstep campaign of short runs, each seed with and without a fault: what the
#: worker-scaling figures run (6 seeds: 12 runs; 24 seeds: 48).
SCALING_CAMPAIGN = """
name = "perf-scaling"
seed = 3
scenarios = ["{scenario}"]
seeds = {seeds}
drivers = ["scenario"]
[run]
clock = "lockstep"
duration = 4
[design]
type = "grid"
budget = {budget}
baseline = true
[[faults]]
name = "sonar_off"
kind = "sonar_off"
target = "all"
start = 1.0
duration = 1.0
"""


def _hilbench(*args: str) -> float:
    """Wall seconds of one `hilbench ...` command, as a user would start it."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "hilbench", *args], capture_output=True,
                          text=True, env=dict(os.environ))
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 1):
        raise RuntimeError(f"hilbench {' '.join(args)}: exit {done.returncode}: "
                           f"{done.stderr[-500:]}")
    return wall


def whole_command(suite: str, out: Path, *extra: str) -> tuple[float, float, int]:
    """`hilbench run SUITE --clock lockstep` end to end: (wall s, simulated s, runs)."""
    wall = _hilbench("run", suite, "--clock", "lockstep", "--out", str(out), *extra)
    runs = json.loads((out / "results.json").read_text())["runs"]
    return wall, sum(float(r["sim_s"]) for r in runs), len(runs)


def command_tail(out: Path) -> float:
    """Seconds from the last DUT's exit (its dut.exit written) to report.html written: what
    a `hilbench run` still did after its last run's DUT was done."""
    exits = [p.stat().st_mtime for p in (out / "runs").glob("*/dut.exit")]
    return (out / "report.html").stat().st_mtime - max(exits)


def report_time(out: Path, repeat: int = 3) -> tuple[float, float, int]:
    """Wall seconds to write out/report.html as `hilbench run` does (the runs read and drawn
    by worker processes, one per core) and with every run in this process, each the fastest
    of `repeat` (taken in turns); and how many workers the first had."""
    from hilbench.reports.html import write_report
    from hilbench.run_pool import cores

    walls: dict[int | None, list[float]] = {None: [], 1: []}
    for _ in range(repeat):
        for jobs, times in walls.items():
            t0 = time.perf_counter()
            write_report(out, jobs=jobs)
            times.append(time.perf_counter() - t0)
    runs = len(json.loads((out / "results.json").read_text())["runs"])
    return min(walls[None]), min(walls[1]), min(runs, cores())


@dataclass(frozen=True)
class CampaignFigures:
    """One campaign command, as its user waits for it."""

    wall_s: float  # the whole command
    first_s: float  # from the start to the first run finished
    pace_s: float  # then: wall seconds per finished run


def campaign_scaling(tmp: Path, seeds: int = 6) -> dict[int, CampaignFigures]:
    """One lockstep campaign of 2 x `seeds` runs on 1 and on 2 workers: the whole command,
    and its steady pace from the finishing times its store records."""
    import sqlite3

    scenario = BUILTIN_DIR.parent / "campaigns" / "scenarios" / "cylinder_near.toml"
    spec = tmp / f"scaling-{seeds}.toml"
    spec.write_text(SCALING_CAMPAIGN.format(scenario=scenario, seeds=list(range(1, seeds + 1)),
                                            budget=2 * seeds))
    out: dict[int, CampaignFigures] = {}
    for workers in (1, 2):
        started = time.time()
        wall = _hilbench("campaign", str(spec), "--workers", str(workers), "--minimise", "0",
                         "--no-progress", "--out", str(tmp / f"scaling-{seeds}-{workers}"))
        store = tmp / f"scaling-{seeds}-{workers}" / "campaign.sqlite"
        with contextlib.closing(sqlite3.connect(store)) as db:
            done = sorted(r[0] for r in db.execute("SELECT finished_at FROM runs"))
        out[workers] = CampaignFigures(wall, done[0] - started,
                                       (done[-1] - done[0]) / max(1, len(done) - 1))
    return out


def main(args: argparse.Namespace) -> int:
    """Print the table; exit 1 if a run failed (its figures would not mean much)."""
    budget = args.seconds if args.seconds is not None else 0.0
    paths = sorted((BUILTIN_DIR / "safety").glob("*.toml"))
    mazes = sorted((BUILTIN_DIR / "maze").glob("*.toml"))
    paths += mazes if budget >= 300 else mazes[:1]
    repeat = getattr(args, "repeat", 1)
    rows = []
    medians: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="perf-lockstep-") as tmp:
        for path in paths:
            runs = [measure(path, Path(tmp)) for _ in range(repeat)]
            r = min(runs, key=lambda run: float(run["wall_s"]))
            r["passed"] = "pass" if all(run["passed"] == "pass" for run in runs) else "FAIL"
            medians[str(r["scenario"])] = statistics.median(float(run["wall_s"]) for run in runs)
            rows.append(r)
            best = f" best of {repeat}, median {medians[str(r['scenario'])]:.2f} s" if (
                repeat > 1) else ""
            print(f"{r['scenario']:<14} {r['passed']:<4} sim {r['sim_s']:6.1f} s  wall "
                  f"{r['wall_s']:5.2f} s (stepping {r['stepping_s']:5.2f})  "
                  f"{r['sim_s'] / r['wall_s']:6.1f}x real time "
                  f"({r['sim_s'] / max(r['stepping_s'], 1e-9):6.1f}x stepping only){best}",
                  flush=True)
            print(f"{'':<19}nodes {r['nodes_s']:5.2f} s [{r['slowest']}]  quiescence "
                  f"{r['settle_s']:5.2f} s (hub turns {r['hub_s']:4.2f} s x{r['hub_asks']:.0f}, "
                  f"DUT waits {r['dut_wait_s']:4.2f} s, bench CAN drains {r['drain_s']:4.2f} s)"
                  f"  DUT CPU {r['dut_cpu_s']:4.2f} s", flush=True)
            own = _bench_own_s(r)
            print(f"{'':<19}the bench's own work {own:5.2f} s: {r['sim_s'] / own:6.1f}x real "
                  "time at most, were the DUT free", flush=True)
        maze = [r for r in rows if str(r["scenario"]).startswith("maze")]
        alone = medians[str(maze[0]["scenario"])]  # the first trial is always measured
        walls = side_by_side(mazes[0], Path(tmp))
        print(f"two maze runs side by side (a campaign's two workers): "
              f"{' and '.join(f'{w:.2f}' for w in walls)} s wall, "
              f"{len(walls) / max(walls):.2f} runs/s; one at a time {1 / alone:.2f} runs/s "
              f"(median {alone:.2f} s)", flush=True)
        from hilbench.perf.startup import RUNS, compiled_modules, help_s
        from hilbench.run_pool import idle_cores, spread

        # Every command below and every fork server pays for compiling what has no bytecode
        # (~0.15 s for the imports of a run): a condition of the figures, like the load.
        fresh, total = compiled_modules()
        stale = "" if fresh == total else (
            " (slower than installed: `python -m compileall src` or scripts/setup.sh)")
        print(f"start-up, in each command below (hilbench --help, best of {RUNS}): "
              f"{min(help_s()):.3f} s (`hilbench perf startup` for where it goes); bytecode "
              f"up to date for {fresh} of the package's {total} modules{stale}", flush=True)
        for suite, longest in (("maze", 270), ("safety", 140)):
            idle = idle_cores()  # what the command's default sees, as it starts
            wall, sim, runs = whole_command(suite, Path(tmp) / f"{suite}-command")
            jobs = spread(runs, idle)
            wall1, _, _ = whole_command(suite, Path(tmp) / f"{suite}-command-1", "--jobs", "1")
            print(f"hilbench run {suite} --clock lockstep, end to end ({jobs} run(s) at "
                  f"once on {idle} idle core(s)): {wall:.2f} s wall for {longest} s of "
                  f"scenarios = {longest / wall:.1f}x real time (target >= 100x); {sim:.0f} s "
                  f"simulated (runs end when decided) = {sim / wall:.1f}x; with --jobs 1 "
                  f"{wall1:.2f} s = {longest / wall1:.1f}x ({wall1 / wall:.2f}x slower)",
                  flush=True)
            if jobs != idle:
                per_core, _, _ = whole_command(suite, Path(tmp) / f"{suite}-command-per-core",
                                            "--jobs", str(idle))
                print(f"{'':<19}one run per idle core (--jobs {idle}) instead: "
                      f"{per_core:.2f} s = {per_core / wall:.2f}x the default's wall time",
                      flush=True)
            if suite == "maze":
                tail = command_tail(Path(tmp) / f"{suite}-command")
                side, alone, workers = report_time(Path(tmp) / f"{suite}-command")
                print(f"{'':<19}after its last DUT exited the command took {tail:.2f} s more "
                      f"(that run's end and report section, the page: the other runs' "
                      f"sections were drawn as they ended); its report.html drawn afresh "
                      f"(`hilbench report`): {side:.2f} s with {workers} worker process(es), "
                      f"{alone:.2f} s in one process = {alone / side:.2f}x", flush=True)
        for seeds in (6, 24):
            one, two = (scaling := campaign_scaling(Path(tmp), seeds))[1], scaling[2]
            print(f"lockstep campaign of {2 * seeds} runs: 1 worker {one.wall_s:.2f} s, 2 "
                  f"workers {two.wall_s:.2f} s = {one.wall_s / two.wall_s:.2f}x (target >= "
                  "1.8x on 2 cores)", flush=True)
            print(f"{'':<19}the first run finished after {one.first_s:.2f} s / "
                  f"{two.first_s:.2f} s (start-up, the fork server's warm-up, one run); then "
                  f"a run every {one.pace_s:.3f} s / {two.pace_s:.3f} s = "
                  f"{one.pace_s / two.pace_s:.2f}x", flush=True)
    for label, group in (("safety suite", [r for r in rows if r not in maze]), ("maze", maze)):
        if group:
            sim = sum(float(r["sim_s"]) for r in group)
            wall = sum(float(r["wall_s"]) for r in group)
            typical = sum(medians[str(r["scenario"])] for r in group)
            median = f" (median runs: {sim / typical:.1f}x)" if repeat > 1 else ""
            own = sum(_bench_own_s(r) for r in group)
            print(f"{label}: {sim:.0f} simulated s in {wall:.1f} wall s = {sim / wall:.1f}x "
                  f"real time{median}; the bench's own work alone {own:.1f} s = "
                  f"{sim / own:.1f}x (target for the maze: >= 100x)")
    return 0 if all(r["passed"] == "pass" for r in rows) else 1
