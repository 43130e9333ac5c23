"""Running a campaign: plan, skip what the store has, run the rest, commit each outcome.

The engine takes any `concurrent.futures.Executor`: a local thread pool whose
threads each wait on one `hilbench run` process (`--workers N`), or a Dask
cluster's `Client.get_executor()` (`--scheduler`). It never runs a run
itself, so a run that crashes its process cannot take the campaign down.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from concurrent.futures import Executor, Future, ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from hilbench.campaign.design import PlannedRun, fault_arg, plan, plan_digest
from hilbench.campaign.execute import (
    CRASHED,
    EXEC,
    RunOutcome,
    execute_run,
    make_task,
    stop_live_runs,
)
from hilbench.campaign.spec import Campaign
from hilbench.campaign.store import STORE_FILE, CampaignStore, PlanRow

#: Called after each committed attempt with (outcome, final, finished, planned).
OnOutcome = Callable[[RunOutcome, bool, int, int], None]


@dataclass(frozen=True)
class CampaignRun:
    """What one start of a campaign did."""

    out_dir: Path
    planned: int
    already_done: int  # finished before this start (a resume)
    ran: int  # attempts made by this start, retries included
    finished: int  # finished runs now in the store


def store_path(out_dir: Path) -> Path:
    """Where a campaign's SQLite store lives in its out dir."""
    return out_dir / STORE_FILE


def plan_rows(runs: list[PlannedRun], fault_args: dict[str, list[str]]) -> list[PlanRow]:
    """The plan as the store keeps it; `fault_args` is each run's fault in --fault form."""
    return [PlanRow(r.key, r.index, r.factors(), dict(r.fault) if r.fault else None,
                    fault_args[r.key], str(r.scenario.path)) for r in runs]


def _crash_outcome(key: str, attempt: int, exc: BaseException) -> RunOutcome:
    # The executor lost the task (a Dask worker died, a pickling error): count it as a crash.
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return RunOutcome(key, CRASHED, attempt, None, None, 0.0, "?",
                      f"BENCH_CRASHED: the executor lost the run: {text}")


def run_campaign(campaign: Campaign, out_dir: Path, executor: Executor | None = None,
                 workers: int = 1, on_outcome: OnOutcome | None = None,
                 launcher: str = EXEC) -> CampaignRun:
    """Run every planned run the store does not hold yet; returns what this start did.

    `executor` None: a local pool of `workers` threads, each driving one run process.
    `launcher`: EXEC starts a fresh interpreter per run (works on any executor); FORK
    forks runs from a warm fork server (cheaper; not inside daemonic Dask workers).
    Raises StoreMismatch when `out_dir` holds another plan.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = plan(campaign)
    by_key = {r.key: r for r in runs}
    with CampaignStore(store_path(out_dir)) as store:
        store.save_plan(campaign.name, plan_digest(runs),
                        plan_rows(runs, {r.key: [fault_arg(r.fault)] if r.fault else []
                                         for r in runs}),
                        {"campaign_file": str(campaign.path.resolve())})
        done = store.finished_keys()
        pending = [r for r in runs if r.key not in done]
        own_pool = executor is None
        pool = ThreadPoolExecutor(max_workers=workers) if own_pool else executor
        ran = 0
        try:
            futures: dict[Future, tuple[str, int]] = {}

            def submit(key: str, attempt: int) -> None:
                task = make_task(by_key[key], campaign, out_dir, attempt, launcher)
                futures[pool.submit(execute_run, task)] = (key, attempt)

            for r in pending:
                # A run killed mid-attempt left no row: it restarts as the same attempt.
                submit(r.key, store.crash_count(r.key) + 1)
            finished = len(done)
            while futures:
                for fut in as_completed(list(futures)):
                    key, attempt = futures.pop(fut)
                    try:
                        outcome = fut.result()
                    except Exception as exc:
                        outcome = _crash_outcome(key, attempt, exc)
                    final = store.commit(outcome)
                    ran += 1
                    if final:
                        finished += 1
                    else:
                        submit(key, attempt + 1)  # a crash of the bench is retried once
                    if on_outcome is not None:
                        on_outcome(outcome, final, finished, len(runs))
                    if not final:
                        break  # as_completed does not see the retry's future; start over
        except BaseException:
            # Stopped (SIGINT/SIGTERM) or failing: the runs under way stop now, each ending
            # its DUT; they leave no row, so --resume starts them again.
            for fut in futures:
                fut.cancel()
            stop_live_runs()
            raise
        finally:
            if own_pool:
                pool.shutdown(wait=True, cancel_futures=True)
        return CampaignRun(out_dir, len(runs), len(done), ran, len(store.finished_keys()))
