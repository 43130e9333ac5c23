"""`hilbench perf campaign`: runs per hour at 1, 2, 4, 8 workers and the per-run overhead.

Each level runs a fresh campaign of short baseline runs (open space, no fault,
`--seconds` long, default 2 s) through the real machinery: plan, one
`hilbench run` process per run, SQLite commits; once with runs forked from
the warm fork server (the `--workers` default) and once with a fresh
interpreter per run (what Dask workers do). Figures per level:

* runs/h: finished runs over the level's wall time; beside it the ideal
  (workers x 3600 / run length) if a run cost nothing beyond its sim time;
* process overhead: a run process's life minus the run's own wall time
  (interpreter start, imports, FMU load, DUT start, teardown);
* campaign overhead: the worker slots' time not spent inside a run process
  (planning, commits, scheduling, the tail where slots sit idle), per run;
* degraded: runs whose `timing` verdict failed (the machine could not keep
  up with real time) -- beyond that point more workers buy nothing;
* cpu s/run: CPU time of a run's processes (bench, DUT, CAN hub): the CPU
  ceiling is cores x 3600 / that runs per hour, whatever the worker count.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

WORKER_LEVELS = (1, 2, 4, 8)


def _campaign_file(folder: Path, runs: int, seconds: float) -> Path:
    path = folder / "perf.toml"
    path.write_text(
        f'name = "perf"\nscenarios = ["basic/open_space.toml"]\n'
        f"seeds = {{first = 0, count = {runs}}}\n"
        f"[run]\nduration = {seconds}\n"
        f'[design]\ntype = "grid"\nbudget = {runs}\nbaseline = true\n', encoding="utf-8")
    return path


def measure(workers: int, runs: int, seconds: float, folder: Path,
            launcher: str = "fork") -> dict[str, float]:
    """One level: run `runs` baseline runs with `workers` side by side; its figures."""
    from hilbench.campaign.engine import run_campaign, store_path
    from hilbench.campaign.spec import load_campaign
    from hilbench.campaign.store import CampaignStore
    from hilbench.campaign.summary import TIMING_VERDICT

    campaign = load_campaign(_campaign_file(folder, runs, seconds))
    load0 = os.getloadavg()[0]
    cpu0 = _children_cpu()
    t0 = time.monotonic()
    run_campaign(campaign, folder / "out", workers=workers, launcher=launcher)
    wall = time.monotonic() - t0
    cpu = _children_cpu() - cpu0
    with CampaignStore(store_path(folder / "out")) as store:
        final = store.final_runs()
    done = [r for r in final if r.record is not None]
    elapsed = sum(r.outcome["elapsed_s"] for r in done)
    own = sum(r.record["wall_s"] for r in done)
    degraded = sum(any(v["name"] == TIMING_VERDICT and not v["passed"]
                       for v in r.record["verdicts"]) for r in done)
    n = max(len(done), 1)
    return {"launcher": launcher, "workers": workers, "runs": len(final),
            "crashed": len(final) - len(done),
            "wall_s": wall, "runs_per_h": len(final) / wall * 3600,
            "ideal_per_h": workers * 3600 / seconds,
            "process_overhead_s": (elapsed - own) / n,
            "campaign_overhead_s": (wall * min(workers, n) - elapsed) / n,
            "degraded": degraded, "load": load0, "cpu_per_run_s": cpu / n}


def _children_cpu() -> float:
    # Run processes and what they waited for (DUT, CAN hub): the runs' whole CPU cost.
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main(args: argparse.Namespace) -> int:
    """Print the scaling table (figures only, nothing asserted)."""
    seconds = args.seconds or 2.0
    print(f"campaign scaling: baseline runs of {seconds:g} s sim time (real time), "
          f"{os.cpu_count()} CPUs; load average at the start of each level shown")
    print(f"{'launcher':>8} {'workers':>7} {'runs':>5} {'wall s':>7} {'runs/h':>7} "
          f"{'ideal/h':>8} {'process ovh s':>13} {'campaign ovh s':>14} {'degraded':>8} "
          f"{'crashed':>7} {'cpu s/run':>9} {'load':>5}")
    for launcher in ("fork", "exec"):
        for workers in WORKER_LEVELS:
            runs = max(4, 2 * workers)
            with tempfile.TemporaryDirectory(prefix="perf-campaign-") as tmp:
                f = measure(workers, runs, seconds, Path(tmp), launcher)
            # Forked runs are the fork server's children: their CPU is not ours to count.
            cpu = "-" if launcher == "fork" else f"{f['cpu_per_run_s']:.2f}"
            print(f"{launcher:>8} {f['workers']:>7} {f['runs']:>5} {f['wall_s']:>7.1f} "
                  f"{f['runs_per_h']:>7.0f} {f['ideal_per_h']:>8.0f} "
                  f"{f['process_overhead_s']:>13.2f} {f['campaign_overhead_s']:>14.2f} "
                  f"{f['degraded']:>8} {f['crashed']:>7} {cpu:>9} {f['load']:>5.1f}", flush=True)
    return 0
