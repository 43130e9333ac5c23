"""A campaign on Dask over mutual TLS, the scheduler and the campaign on one simulated host
and two workers on another (network namespaces); one worker is SIGKILLed mid-campaign.
Every planned run is recorded exactly once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support import REPO_ROOT, hilbench

from hilbench.campaign.design import plan
from hilbench.campaign.spec import load_campaign
from hilbench.campaign.store import CampaignStore
from hilbench.netns import NetnsUnavailable, linked_hosts

pytestmark = pytest.mark.slow
PORT = 8786

CAMPAIGN = """
name = "dask-tls"
seed = 5
scenarios = ["basic/open_space.toml", "safety/ahead.toml"]
seeds = [1, 2]
[run]
duration = 2.0
clock = "lockstep"
[design]
type = "grid"
budget = 8
baseline = true
[[faults]]
kind = "sonar_off"
target = "all"
start = 0.5
duration = 0.5
"""


def _tls_args(lab: Path) -> list[str]:
    return ["--tls-ca-file", str(lab / "ca.pem"), "--tls-cert", str(lab / "hilbench-dask.pem"),
            "--tls-key", str(lab / "hilbench-dask.key")]


def _finished(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with CampaignStore(db) as store:
            return len(store.finished_keys())
    except Exception:  # the store is being created
        return 0


def test_campaign_on_dask_over_tls_survives_a_killed_worker(bench_built, tmp_path) -> None:
    pytest.importorskip("distributed")
    lab = tmp_path / "lab"
    assert hilbench("certs", str(lab), "--dask").returncode == 0
    path = tmp_path / "campaign.toml"
    path.write_text(CAMPAIGN, encoding="utf-8")
    planned = sorted(r.key for r in plan(load_campaign(path)))
    out = tmp_path / "out"
    env = dict(os.environ)
    procs: list[subprocess.Popen] = []
    try:
        with linked_hosts(f"d{os.getpid() % 10000}", 43, a_netns=False) as (here, there):
            address = f"tls://{here.address}:{PORT}"
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                 here.address, "--port", str(PORT), "--protocol", "tls",
                 "--dashboard-address", ":0", *_tls_args(lab)],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            time.sleep(3.0)
            workers = [subprocess.Popen(there.command(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
                 "1", "--no-nanny", "--name", f"w{i}", "--dashboard-address", ":0",
                 *_tls_args(lab)]), env=env, cwd=REPO_ROOT,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for i in range(2)]
            procs += workers
            campaign = subprocess.Popen(
                [sys.executable, "-m", "hilbench", "campaign", str(path), "--out", str(out),
                 "--scheduler", address, "--tls", str(lab), "--minimise", "0",
                 "--no-progress"], env=env, cwd=REPO_ROOT, text=True,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            procs.append(campaign)
            deadline = time.monotonic() + 300
            while _finished(out / "campaign.sqlite") < 2:
                assert campaign.poll() is None, campaign.communicate()[1]
                assert time.monotonic() < deadline, "no run finished"
                time.sleep(0.2)
            workers[0].send_signal(signal.SIGKILL)  # mid-campaign, a run likely in flight
            _o, err = campaign.communicate(timeout=600)
    except NetnsUnavailable as exc:
        pytest.skip(f"network namespaces cannot be made here: {exc}")
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert campaign.returncode in (0, 1), err
    with CampaignStore(out / "campaign.sqlite") as store:
        final = store.final_runs()
        attempts = store.attempts()
    assert sorted(r.key for r in final) == planned  # every planned run, each exactly once
    for key in planned:
        assert [a[2] for a in attempts if a[0] == key].count("done") == 1, key
    assert all(r.record is not None for r in final), err
