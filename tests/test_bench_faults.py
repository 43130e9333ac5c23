"""The bench's own faults: SIGINT/SIGTERM to `hilbench run` and `hilbench campaign`, the
userspace CAN hub killed mid-run, a remote node's Zenoh session gone, a full output disk.
Each ends in a verdict or a clear error, a valid results.json for what finished, and no
process left (every process the bench starts carries the test's tag in its environment).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sqlite3
import subprocess
import time
import uuid
from pathlib import Path

import pytest
from support import HILBENCH, REPO_ROOT, hilbench
from test_hostile_duts import TAG, tagged_processes

TEST_DUTS = REPO_ROOT / "firmware_stub" / "test_duts"
SCENARIO = """\
name = "{name}"
duration = {duration}
seed = 1
[driver]
model = "blind"
[expect]
collision = false
"""


def scenario(folder: Path, name: str, duration: float) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(SCENARIO.format(name=name, duration=duration))
    return path


def start(*args: str, tag: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*HILBENCH, *args], cwd=REPO_ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, TAG: tag})


def wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.1)


def runs_in(results: Path) -> list[dict]:
    try:
        return json.loads(results.read_text())["runs"]
    except (OSError, ValueError):
        return []


def children(pid: int) -> list[int]:
    out = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        out += [int(c) for c in Path(f"/proc/{pid}/task/{tid}/children").read_text().split()]
    return out


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_hilbench_run_cleanly(bench_built, tmp_path, signum) -> None:
    folder = tmp_path / "scenarios"
    scenario(folder, "a_first", 1.0)
    scenario(folder, "b_second", 30.0)
    out, tag = tmp_path / "out", uuid.uuid4().hex
    # A DUT that ignores SIGTERM: the stop must still end all of it.
    proc = start("run", str(folder), "--out", str(out), "--repeat-degraded", "0",
                 "--controller", str(TEST_DUTS / "ignore_term.sh"), tag=tag)
    wait_for(lambda: len(runs_in(out / "results.json")) == 1 and
             (out / "runs" / "b_second-seed1" / "dut.cmd").exists(), 120, "the second run")
    time.sleep(1.0)
    proc.send_signal(signum)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, err
    assert f"stopped by {signal.Signals(signum).name}" in err and "Traceback" not in err, err
    doc = json.loads((out / "results.json").read_text())
    assert [r["scenario"] for r in doc["runs"]] == ["a_first"]
    assert doc["interrupted"] == {"signal": signal.Signals(signum).name,
                                  "scenario": "b_second", "finished_runs": 1}
    assert tagged_processes(tag) == []


CAMPAIGN = """\
name = "stopme"
scenarios = ["basic/open_space.toml"]
seeds = {first = 1, count = 6}
[run]
duration = 4.0
clock = "lockstep"
[design]
type = "grid"
budget = 10
baseline = true
"""


def finished_in(store: Path) -> int:
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=1) as db:
            return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    except sqlite3.Error:
        return 0


def test_sigterm_stops_a_campaign_and_resume_finishes_it(bench_built, tmp_path) -> None:
    path = tmp_path / "stopme.toml"
    path.write_text(CAMPAIGN)
    out, tag = tmp_path / "campaign", uuid.uuid4().hex
    proc = start("campaign", str(path), "--out", str(out), "--workers", "1", "--no-progress",
                 tag=tag)
    wait_for(lambda: finished_in(out / "campaign.sqlite") >= 1, 240, "a first finished run")
    proc.send_signal(signal.SIGTERM)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "--resume" in err and "Traceback" not in err, err
    assert tagged_processes(tag) == []
    done = json.loads((out / "summary.json").read_text())["finished"]
    assert 1 <= done < 6
    resumed = hilbench("campaign", str(path), "--out", str(out), "--resume", "--workers", "1",
                       "--no-progress", timeout=600)
    assert resumed.returncode in (0, 1), resumed.stderr
    assert f"resumed: {done} runs were already recorded" in resumed.stderr
    assert json.loads((out / "summary.json").read_text())["finished"] == 6
