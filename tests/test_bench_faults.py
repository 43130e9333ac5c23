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
from test_hostile_duts import SCENARIO, TAG, tagged_processes

TEST_DUTS = REPO_ROOT / "firmware_stub" / "test_duts"


def scenario(folder: Path, name: str, duration: float) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(SCENARIO.format(name=name, duration=duration))
    return path


def _sigint_heard() -> None:
    # A background job (`nohup make test &`) starts with SIGINT ignored, and the bench
    # rightly keeps a signal ignored that it was started with; the command under test here
    # is one a user started in the foreground.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(*args: str, tag: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*HILBENCH, *args], cwd=REPO_ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, TAG: tag}, preexec_fn=_sigint_heard)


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


def test_the_userspace_can_hub_killed_mid_run(bench_built, tmp_path) -> None:
    path = scenario(tmp_path, "hubkill", 20.0)
    out, tag = tmp_path / "out", uuid.uuid4().hex
    proc = start("run", str(path), "--out", str(out), "--can-backend", "userspace",
                 "--repeat-degraded", "0", tag=tag)
    bus_log = out / "runs" / "hubkill-seed1" / "bus.jsonl"
    wait_for(lambda: bus_log.exists() and bus_log.stat().st_size > 50_000, 120, "the run")
    hubs = [p for p in children(proc.pid) if "hilvcan-hub" in cmdline(p)]
    assert len(hubs) == 1, [cmdline(p) for p in children(proc.pid)]
    os.kill(hubs[0], signal.SIGKILL)
    _out, err = proc.communicate(timeout=120)
    assert "Traceback" not in err, err
    if proc.returncode == 1:  # the usual case: the run ends with a verdict saying so
        (record,) = runs_in(out / "results.json")
        bad = {v["name"]: v["detail"] for v in record["verdicts"] if not v["passed"]}
        assert "BENCH_FAULT" in bad["bench_can"], bad
    else:  # the hub went while a socket was being opened: a clear error instead
        assert proc.returncode == 2 and "the bench's own CAN failed" in err, err
    assert tagged_processes(tag) == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_remote_node_whose_session_goes_is_a_verdict(bench_built, tmp_path) -> None:
    path = scenario(tmp_path, "split", 12.0)
    out, tag = tmp_path / "out", uuid.uuid4().hex
    endpoint, run_id = f"tcp/127.0.0.1:{_free_port()}", f"gone-{uuid.uuid4().hex[:8]}"
    runner = start("run", str(path), "--out", str(out), "--zenoh-listen", endpoint,
                   "--remote-node", "plant", "--run-id", run_id, tag=tag)
    time.sleep(1.0)
    node = start("node", "plant", "--scenario", str(path), "--run-id", run_id, "--connect",
                 endpoint, "--out", str(tmp_path / "node"), tag=tag)
    bus_log = out / "runs" / "split-seed1" / "bus.jsonl"
    wait_for(lambda: bus_log.exists() and bus_log.stat().st_size > 50_000, 120, "the run")
    node.kill()  # the node's process, and with it its Zenoh session, is gone
    node.communicate(timeout=30)
    _out, err = runner.communicate(timeout=120)
    assert runner.returncode == 1 and "Traceback" not in err, err
    (record,) = runs_in(out / "results.json")
    bad = {v["name"]: v["detail"] for v in record["verdicts"] if not v["passed"]}
    assert "remote node plant left the run" in bad["bench_remote"], bad
    assert tagged_processes(tag) == []


def test_a_full_output_disk_is_a_clear_error(bench_built, tmp_path) -> None:
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(disk)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {mounted.stderr.strip()}")
    try:
        folder = tmp_path / "scenarios"
        scenario(folder, "a_fits", 0.5)
        scenario(folder, "b_overflows", 20.0)
        tag = uuid.uuid4().hex
        proc = start("run", str(folder), "--out", str(disk / "out"), "--clock", "lockstep",
                     tag=tag)
        _out, err = proc.communicate(timeout=300)
        assert proc.returncode == 2, err
        last = err.strip().splitlines()[-1]
        assert "No space left on device" in last and "b_overflows" in last, err
        assert "Traceback" not in err, err
        # What finished before the disk filled is still there and valid.
        assert [r["scenario"] for r in runs_in(disk / "out" / "results.json")] == ["a_fits"]
        assert tagged_processes(tag) == []
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_what_a_killed_bench_left_is_ended_by_the_next(bench_built, tmp_path) -> None:
    """SIGKILL leaves a bench no clean-up: its DUT runs on, in its cgroup. The next bench
    finds the group of a bench that is gone and ends what is in it."""
    if not Path("/proc/self/cgroup").read_text().startswith("0::") and not any(
            "cgroup2" in line for line in Path("/proc/self/mounts").read_text().splitlines()):
        pytest.skip("no cgroup2 here: nothing outlives a SIGKILLed bench's session")
    path = scenario(tmp_path, "killed", 30.0)
    out, tag = tmp_path / "out", uuid.uuid4().hex
    proc = start("run", str(path), "--out", str(out), "--controller",
                 str(TEST_DUTS / "ignore_term.sh"), tag=tag)
    wait_for(lambda: (out / "runs" / "killed-seed1" / "dut.cmd").exists(), 120, "the DUT")
    time.sleep(1.0)
    proc.kill()
    proc.communicate(timeout=30)
    left = tagged_processes(tag)
    if not any(name == "sleep" for _pid, name in left):
        pytest.skip(f"the DUT did not outlive its bench here ({left})")
    nxt = hilbench("run", str(scenario(tmp_path, "next", 1.0)), "--clock", "lockstep",
                   "--out", str(tmp_path / "next"), timeout=300)
    assert nxt.returncode == 0, nxt.stderr
    (record,) = runs_in(tmp_path / "next" / "results.json")
    # This run ended them, or another bench that started meanwhile did (any bench sweeps).
    stale = set(record["containment"]["stale_killed"])
    wait_for(lambda: not [p for p in tagged_processes(tag) if p[1] == "sleep"], 10,
             "the stale DUT to go")
    assert not stale or {p for p, name in left if name == "sleep"} <= stale, (left, stale)
