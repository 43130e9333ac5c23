"""Campaigns end to end with real (short, real-time) runs of the reference controller.

* SIGKILL of the campaign halfway, then --resume: every planned run recorded
  exactly once, no finished run redone, no run process left behind;
* a Dask LocalCluster (`--scheduler`) gives the same run keys and verdicts
  as `--workers`;
* minimisation shrinks a known failing case (every echo missed while driving at
  a cylinder: the reference controller trusts the silent ring and collides)
  into a smaller case that still fails. (A pop-up inside the stopping distance
  no longer serves: the bench excuses it as physically unavoidable.)
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from support import REPO_ROOT

from hilbench.campaign.design import plan
from hilbench.campaign.execute import make_task
from hilbench.campaign.minimise import minimise
from hilbench.campaign.spec import load_campaign
from hilbench.campaign.store import CampaignStore
from hilbench.scenario import load_scenario

ROOT = REPO_ROOT
pytestmark = pytest.mark.slow

FORWARD = ('{name = "fwd", model = "keypress", '
           'timeline = [{t = 0, keys = ""}, {t = 0.5, keys = "up"}]}')

KILL_CAMPAIGN = f"""
name = "killme"
seed = 11
scenarios = ["basic/open_space.toml", "safety/ahead.toml"]
seeds = [1, 2, 3]
drivers = ["scenario", {FORWARD}]
[run]
duration = 2.0
clock = "lockstep"
[design]
type = "lhs"
budget = 24
baseline = true
[[faults]]
kind = "world_popup"
target = "world"
start = {{min = 0.8, max = 1.2}}
ahead = [0.15, 1.5]
[[faults]]
kind = "sonar_off"
target = ["all", "sensor0"]
start = 0.5
duration = {{min = 0.3, max = 1.0}}
"""

PARITY_CAMPAIGN = f"""
name = "parity"
scenarios = ["{ROOT / "src" / "hilbench" / "campaigns" / 'scenarios' / 'cylinder_near.toml'}"]
seeds = [1]
drivers = [{FORWARD}]
[run]
duration = 4.0
clock = "lockstep"
[design]
type = "grid"
budget = 4
baseline = true
[[faults]]
kind = "sonar_miss"
target = "all"
start = 0.5
[[faults]]
kind = "can_silent"
target = "joystick"
start = 1.0
[[faults]]
kind = "sonar_off"
target = "all"
start = 1.0
duration = 0.5
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "campaign.toml"
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}


def _campaign_cmd(path: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "hilbench", "campaign", str(path), "--out", str(out),
            "--minimise", "0", "--no-progress", *extra]


def _finished(db: Path) -> int:
    if not db.exists():
        return 0
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:  # the schema is not there yet
        return 0
    finally:
        con.close()


def _run_processes(out: Path) -> list[str]:
    """Live processes writing into this campaign's folder: run processes (forked or
    exec'd, their stdout is the run's log), their DUTs (stdout recorded with the run)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            target = os.readlink(f"/proc/{pid}/fd/1")
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if target.startswith(str(out)):
            found.append(f"{pid}: {cmd} > {target}")
    return found


def test_sigkill_halfway_then_resume_records_every_run_exactly_once(tmp_path: Path) -> None:
    path = _write(tmp_path, KILL_CAMPAIGN)
    out = tmp_path / "out"
    db = out / "campaign.sqlite"
    planned = [r.key for r in plan(load_campaign(path))]
    assert len(planned) == 24
    proc = subprocess.Popen(_campaign_cmd(path, out, "--workers", "4"), env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        # Kill with runs in flight: they are what this test is about.
        while _finished(db) < 8 or not _run_processes(out):
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    # The runs in flight die with the campaign (PDEATHSIG), not left to write into folders.
    for _ in range(100):
        if not _run_processes(out):
            break
        time.sleep(0.2)
    assert _run_processes(out) == []

    with CampaignStore(db) as store:
        before = store.finished_keys()
        attempts_before = store.attempts()
    assert 8 <= len(before) < 24, "kill the campaign halfway, not at the end"
    stamps = {k: (out / "runs" / k / "results.json").stat().st_mtime_ns
              for k in before if (out / "runs" / k / "results.json").exists()}

    again = subprocess.run(_campaign_cmd(path, out, "--workers", "4", "--resume"), env=_env(),
                           capture_output=True, text=True, timeout=600)
    assert again.returncode in (0, 1), again.stderr
    assert f"resumed: {len(before)} runs were already recorded" in again.stderr

    with CampaignStore(db) as store:
        final = store.final_runs()
        attempts = store.attempts()
    keys = [r.key for r in final]
    assert sorted(keys) == sorted(planned)  # every planned run, each exactly once
    # Nothing finished before the kill was run again: no new attempt, folder untouched.
    assert [a for a in attempts if a[0] in before] == \
        [a for a in attempts_before if a[0] in before]
    for k, stamp in stamps.items():
        assert (out / "runs" / k / "results.json").stat().st_mtime_ns == stamp
    for r in final:
        mine = [a for a in attempts if a[0] == r.key]
        assert [a[2] for a in mine].count("done") <= 1
        assert len(mine) == r.attempts <= 2
        if r.record is not None:
            assert r.record["run_dir"].startswith(str(out / "runs" / r.key))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["finished"] == summary["planned"] == 24
    assert (out / "campaign.html").read_text().count("<table>") >= 2


def _verdicts(out: Path) -> dict[str, list[tuple[str, bool]]]:
    with CampaignStore(out / "campaign.sqlite") as store:
        return {r.key: sorted((v["name"], v["passed"]) for v in r.record["verdicts"]
                              if v["name"] != "timing")  # real-time lateness varies with load
                for r in store.final_runs() if r.record is not None}


def test_dask_local_cluster_gives_the_same_records_as_workers(tmp_path: Path,
                                                               monkeypatch) -> None:
    distributed = pytest.importorskip("distributed")
    path = _write(tmp_path, PARITY_CAMPAIGN)
    local = subprocess.run(_campaign_cmd(path, tmp_path / "local", "--workers", "2"),
                           env=_env(), capture_output=True, text=True, timeout=600)
    assert local.returncode == 1, local.stderr  # the blind ring collides
    monkeypatch.setenv("PYTHONPATH", _env()["PYTHONPATH"])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None,
                                  processes=True) as cluster:
        dask = subprocess.run(_campaign_cmd(path, tmp_path / "dask", "--scheduler",
                                            cluster.scheduler_address),
                              env=_env(), capture_output=True, text=True, timeout=600)
    assert dask.returncode == 1, dask.stderr
    a, b = _verdicts(tmp_path / "local"), _verdicts(tmp_path / "dask")
    assert len(a) == 4
    assert a == b
    blind = next(k for k in a if any(n == "fault0:sonar_miss:all" for n, _ in a[k]))
    assert ("collision", False) in a[blind]


def test_minimise_shrinks_a_known_failing_case_that_still_fails(tmp_path: Path) -> None:
    c = load_campaign(_write(tmp_path, PARITY_CAMPAIGN))
    run = next(r for r in plan(c) if r.fault_name == "sonar_miss")
    m = minimise(make_task(run, c, tmp_path / "out"), run.fault, tmp_path / "min", budget=6)
    assert m.confirmed, [p.__dict__ for p in m.probes]
    remaining = m.original_duration - m.original["start"]
    assert (m.fault.get("duration", remaining) < remaining or m.fault.get("rate", 1.0) < 1.0
            or m.duration < m.original_duration), m
    # The written file replays on its own and is the case that failed.
    case = load_scenario(m.scenario_file)
    assert case.duration == m.duration and dict(case.faults[-1]) == m.fault
    record = json.loads((Path(m.confirm_runs[-1]) / "results.json").read_text())["runs"][0]
    failed = [v["name"] for v in record["verdicts"] if not v["passed"] and v["name"] != "timing"]
    assert failed, record["verdicts"]  # it still fails, and not merely on bench timing
    assert record["scenario_path"].endswith("scenario.toml") and record["cli_faults"] == []
