"""One campaign run, isolated in its own `hilbench run` process and folder.

`execute_run` is a plain function of a picklable task, so the local worker
pool and a Dask cluster run exactly the same code. The task carries the
run's scenario as TOML text (workers on other hosts need no shared disk for
inputs); the outcome carries the results.json record back.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import tomli_w

from hilbench.campaign.design import PlannedRun, fault_arg
from hilbench.campaign.fork_server import EXEC, FORK, fork_context
from hilbench.campaign.orphan import die_with_parent
from hilbench.campaign.spec import Campaign
from hilbench.containment.limits import limit_args

#: The scenario file each run folder holds (what `hilbench run` was given).
SCENARIO_FILE = "scenario.toml"
#: The run process's own stdout and stderr.
LOG_FILE = "campaign-run.log"
#: Grace between SIGTERM and SIGKILL when a run overstays its timeout.
TERM_GRACE_S = 10.0
#: Exit codes of `hilbench run` that mean "judged" (0 all passed, 1 a verdict failed).
JUDGED_EXITS = (0, 1)

DONE, CRASHED = "done", "crashed"


@dataclass
class RunTask:
    """Everything a worker needs to run one planned run."""

    key: str
    run_dir: str
    scenario_toml: str
    seed: int
    fault_args: list[str] = field(default_factory=list)  # extra --fault (the file has the rest)
    controller: str | None = None  # None: the worker's reference controller
    timeout_s: float = 120.0
    attempt: int = 1
    launcher: str = "exec"  # EXEC (a fresh interpreter) or FORK (from a warm fork server)
    clock: str = "realtime"  # or "lockstep": the DUT on virtual time (src/hilbench/lockstep)
    limit_args: list[str] = field(default_factory=list)  # --dut-limit NAME=VALUE options


@dataclass
class RunOutcome:
    """What came back from one attempt: the record, or why there is none."""

    key: str
    status: str  # DONE or CRASHED
    attempt: int
    record: dict[str, Any] | None
    returncode: int | None
    elapsed_s: float  # the whole attempt, process start to exit, on the worker
    host: str
    error: str = ""

    def as_dict(self, record: bool = True) -> dict[str, Any]:
        """The fields as a dict (shallow: the record is shared, not copied), without the
        record when `record` is False."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if record or f.name != "record"}


def scenario_text(run: PlannedRun, campaign: Campaign) -> str:
    """The run's scenario file: the base scenario with the campaign's overrides."""
    raw = dict(run.scenario.raw)
    raw["name"] = run.scenario.name  # the file is scenario.toml; keep the real name
    if campaign.duration is not None:
        raw["duration"] = campaign.duration
        goal = raw.get("expect", {}).get("goal")
        if isinstance(goal, dict) and goal.get("within", 0) > campaign.duration:
            # A goal beyond the shortened run could never be reached; judge it at the end.
            raw["expect"] = {**raw["expect"], "goal": {**goal, "within": campaign.duration}}
    if run.driver.table is not None:
        raw["driver"] = dict(run.driver.table)
    if run.fault is not None:
        # In the file rather than as --fault: the scenario's oracles (e.g. "no safe stop
        # without faults") judge by the scenario's own [[faults]].
        raw["faults"] = [*raw.get("faults", []), dict(run.fault)]
    header = (f"# Campaign {campaign.name!r}, run {run.key}: {run.scenario.path}\n"
              f"# with the campaign's overrides and fault"
              f"{' ' + fault_arg(run.fault) if run.fault else ''}.\n")
    return header + tomli_w.dumps(raw)


def make_task(run: PlannedRun, campaign: Campaign, out_dir: Path, attempt: int = 1,
              launcher: str = EXEC) -> RunTask:
    """The task for one planned run, its folder under `out_dir/runs/<key>`."""
    duration = campaign.duration or run.scenario.duration
    timeout = campaign.timeout_s or duration * 4 + 60
    return RunTask(key=run.key, run_dir=str(out_dir / "runs" / run.key),
                   scenario_toml=scenario_text(run, campaign), seed=run.seed,
                   controller=campaign.controller, timeout_s=timeout, attempt=attempt,
                   launcher=launcher, clock=campaign.clock,
                   limit_args=limit_args(campaign.limits))


def run_command(task: RunTask, scenario_path: Path) -> list[str]:
    """The `hilbench run` arguments of a task (after `python -m hilbench.campaign.child`)."""
    args = ["run", str(scenario_path), "--out", task.run_dir, "--seed", str(task.seed)]
    for f in task.fault_args:
        args += ["--fault", f]
    if task.controller is not None:
        args += ["--controller", task.controller]
    if task.clock != "realtime":
        args += ["--clock", task.clock]
    return args + list(task.limit_args)


def _env() -> dict[str, str]:
    # The worker may not have the package installed, only importable from where this one is.
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return env


def _tail(path: Path, limit: int = 2000) -> str:
    try:
        data = path.read_bytes()
    except OSError:
        return ""
    return data[-limit:].decode("utf-8", "replace")


def execute_run(task: RunTask) -> RunOutcome:
    """Run one task in a fresh `hilbench run` process; never raises for a failed run."""
    run_dir = Path(task.run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    with open(run_dir.with_name(run_dir.name + ".lock"), "w") as lock:
        # A Dask task whose client was killed runs on to its end; its resubmission waits
        # here instead of sharing the folder with it.
        fcntl.flock(lock, fcntl.LOCK_EX)
        return _execute_locked(task, run_dir)


def _execute_locked(task: RunTask, run_dir: Path) -> RunOutcome:
    t0 = time.monotonic()
    # A killed earlier attempt may have left a results.json that is not this attempt's.
    shutil.rmtree(run_dir, ignore_errors=True)
    run_dir.mkdir(parents=True)
    scenario_path = run_dir / SCENARIO_FILE
    scenario_path.write_text(task.scenario_toml, encoding="utf-8")
    host = socket.gethostname()
    log_path = run_dir / LOG_FILE
    launch = _launch_forked if task.launcher == FORK else _launch_exec
    rc, timed_out = launch(run_command(task, scenario_path), log_path, task.timeout_s)
    elapsed = round(time.monotonic() - t0, 3)
    record = _read_record(run_dir / "results.json")
    if timed_out:
        return RunOutcome(task.key, CRASHED, task.attempt, None, rc, elapsed, host,
                          f"TIMEOUT: killed after {task.timeout_s:g} s\n{_tail(log_path)}")
    if rc in JUDGED_EXITS and record is not None:
        return RunOutcome(task.key, DONE, task.attempt, record, rc, elapsed, host)
    why = f"exit status {rc}" if rc is None or rc >= 0 else f"killed by signal {-rc}"
    return RunOutcome(task.key, CRASHED, task.attempt, None, rc, elapsed, host,
                      f"BENCH_CRASHED: {why}, no record\n{_tail(log_path)}")


#: Run processes of this campaign process now running: stopped together when it is.
_live: set[Any] = set()
_live_lock = threading.Lock()


def stop_live_runs() -> int:
    """SIGTERM every run process still running (each then ends its DUT and hub and exits);
    returns how many there were."""
    with _live_lock:
        procs = list(_live)
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
    return len(procs)


@contextlib.contextmanager
def _tracked(proc: Any):
    with _live_lock:
        _live.add(proc)
    try:
        yield proc
    finally:
        with _live_lock:
            _live.discard(proc)


def _launch_exec(args: list[str], log_path: Path, timeout_s: float) -> tuple[int | None, bool]:
    """A fresh interpreter per run: slower to start, works anywhere (Dask workers too)."""
    cmd = [sys.executable, "-m", "hilbench.campaign.child", *args]
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, env=_env(),
                                preexec_fn=functools.partial(die_with_parent, os.getpid()))
        with _tracked(proc):
            return _wait_exec(proc, timeout_s)


def _wait_exec(proc: subprocess.Popen, timeout_s: float) -> tuple[int | None, bool]:
    try:
        return proc.wait(timeout=timeout_s), False
    except subprocess.TimeoutExpired:
        proc.terminate()
        try:
            return proc.wait(timeout=TERM_GRACE_S), True
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait(), True
    except BaseException:
        # The worker itself is going down: do not leave the run behind.
        with contextlib.suppress(ProcessLookupError):
            proc.terminate()
        raise


def _launch_forked(args: list[str], log_path: Path, timeout_s: float) -> tuple[int | None, bool]:
    """A run forked from a warm fork server: the same isolation, a much cheaper start."""
    from hilbench.campaign.child import run_forked

    proc = fork_context().Process(target=run_forked, args=(args, str(log_path), os.getpid()),
                                   name="hilbench-run")
    proc.start()
    with _tracked(proc):
        return _wait_forked(proc, timeout_s)


def _wait_forked(proc: Any, timeout_s: float) -> tuple[int | None, bool]:
    try:
        proc.join(timeout_s)
        if proc.exitcode is not None:
            return proc.exitcode, False
        proc.terminate()
        proc.join(TERM_GRACE_S)
        if proc.exitcode is None:
            proc.kill()
            proc.join()
        return proc.exitcode, True
    except BaseException:
        with contextlib.suppress(Exception):
            proc.terminate()
        raise
    finally:
        with contextlib.suppress(ValueError):
            proc.close()


def _read_record(path: Path) -> dict[str, Any] | None:
    try:
        runs = json.loads(path.read_text(encoding="utf-8"))["runs"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return runs[0] if isinstance(runs, list) and len(runs) == 1 else None
