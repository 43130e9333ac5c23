"""`hilbench run --jobs`: lockstep runs side by side, one worker process each, record what
they record one at a time; real-time runs never share the machine; a stop signal ends
every worker's run cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from support import HILBENCH, REPO_ROOT, hilbench
from test_hostile_duts import SCENARIO, TAG, tagged_processes

RECORDINGS = ("bus.jsonl", "can.log", "ultrasonic.tlog")


def _scenarios(folder: Path, durations: dict[str, float]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, duration in durations.items():
        (folder / f"{name}.toml").write_text(SCENARIO.format(name=name, duration=duration))
    return folder


def _runs(out: Path) -> dict[str, dict]:
    return {r["scenario"]: r for r in json.loads((out / "results.json").read_text())["runs"]}


@pytest.mark.slow
def test_lockstep_runs_side_by_side_record_what_they_record_alone(bench_built,
                                                                 tmp_path) -> None:
    # The last run is the longest: the first two end, and their workers are free, while it
    # goes on.
    folder = _scenarios(tmp_path / "s", {"a_one": 6.0, "b_two": 6.0, "c_three": 40.0})
    for jobs in ("1", "2"):
        done = hilbench("run", str(folder), "--clock", "lockstep", "--jobs", jobs, "--mcap",
                        "--out", str(tmp_path / f"jobs{jobs}"), timeout=600)
        assert done.returncode == 0, done.stderr
    alone, together = tmp_path / "jobs1", tmp_path / "jobs2"
    # Results in the scenarios' order, with the same verdicts.
    assert list(_runs(together)) == ["a_one", "b_two", "c_three"]
    for name, record in _runs(alone).items():
        assert [(v["name"], v["passed"]) for v in _runs(together)[name]["verdicts"]] == [
            (v["name"], v["passed"]) for v in record["verdicts"]]
        for f in RECORDINGS:
            a = (alone / "runs" / f"{name}-seed1" / f).read_bytes()
            assert a == (together / "runs" / f"{name}-seed1" / f).read_bytes(), (name, f)
    # They did run at once: the second DUT started before the first one's run ended.
    first, second = (together / "runs" / f"{n}-seed1" for n in ("a_one", "b_two"))
    assert (second / "dut.cmd").stat().st_mtime < (first / "dut.exit").stat().st_mtime
    # The workers the first two runs left free exported their MCAP (and drew their report
    # sections) while the last run went on; the page is the one drawn afresh from the folder.
    last = together / "runs" / "c_three-seed1"
    assert (first / "bus.mcap").stat().st_mtime < (last / "dut.exit").stat().st_mtime
    page = (together / "report.html").read_bytes()
    from hilbench.reports.outdir import finish_out_dir

    assert finish_out_dir(together, mcap=True).read_bytes() == page


@pytest.mark.parametrize(("extra", "why"), [
    (["--clock", "realtime"], "real-time runs"),
    (["--clock", "lockstep", "--controller", "external"], "external controller"),
    (["--clock", "lockstep", "--can", "vcan7"], "--can names one set"),
])
def test_jobs_that_cannot_be_honoured_exit_2(tmp_path, extra, why) -> None:
    folder = _scenarios(tmp_path / "s", {"a_one": 1.0, "b_two": 1.0})
    done = hilbench("run", str(folder), "--jobs", "2", *extra, "--out", str(tmp_path / "o"))
    assert done.returncode == 2, done.stderr
    assert "--jobs 2" in done.stderr and why in done.stderr and "Traceback" not in done.stderr


def test_jobs_below_one_exit_2(tmp_path) -> None:
    folder = _scenarios(tmp_path / "s", {"a_one": 1.0})
    done = hilbench("run", str(folder), "--jobs", "0", "--out", str(tmp_path / "o"))
    assert done.returncode == 2 and "--jobs 0: give 1 or more" in done.stderr, done.stderr


@pytest.mark.slow
def test_sigterm_stops_every_worker_run_cleanly(bench_built, tmp_path) -> None:
    folder = _scenarios(tmp_path / "s", {"a_long": 600.0, "b_long": 600.0, "c_never": 1.0})
    out, tag = tmp_path / "out", uuid.uuid4().hex
    proc = subprocess.Popen([*HILBENCH, "run", str(folder), "--clock", "lockstep",
                             "--jobs", "2", "--out", str(out)], cwd=REPO_ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, TAG: tag})
    deadline = time.monotonic() + 120
    while not all((out / "runs" / f"{n}-seed1" / "dut.cmd").exists()
                  for n in ("a_long", "b_long")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "stopped by SIGTERM" in err and "Traceback" not in err, err
    doc = json.loads((out / "results.json").read_text())
    assert doc["runs"] == [] and doc["interrupted"]["signal"] == "SIGTERM"
    assert not (out / "runs" / "c_never-seed1").exists()  # never started
    assert tagged_processes(tag) == []


# `hilbench run` whose workers take their time over drawing the report sections, so that
# a stop lands after every run has ended but before report.html is written.
SLOW_DRAWING = """
import sys, time
import hilbench.reports.outdir as outdir
from hilbench.cli import main

draw = outdir.finish_run

def slow_finish_run(*args, **kwargs):
    time.sleep(60)
    return draw(*args, **kwargs)

outdir.finish_run = slow_finish_run
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_a_stop_while_the_workers_draw_the_report_keeps_every_run(bench_built,
                                                                  tmp_path) -> None:
    folder = _scenarios(tmp_path / "s", {"a_one": 2.0, "b_two": 2.0})
    out, tag = tmp_path / "out", uuid.uuid4().hex
    proc = subprocess.Popen([sys.executable, "-c", SLOW_DRAWING, "run", str(folder),
                             "--clock", "lockstep", "--jobs", "2", "--out", str(out)],
                            cwd=REPO_ROOT, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env={**os.environ, TAG: tag})
    deadline = time.monotonic() + 120
    # results.json (replaced whole after every run) holding both: the workers are drawing.
    while not ((out / "results.json").exists() and len(_runs(out)) == 2):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "every run had finished" in err and "Traceback" not in err, err
    assert f"hilbench report {out}" in err, err
    doc = json.loads((out / "results.json").read_text())
    assert [r["scenario"] for r in doc["runs"]] == ["a_one", "b_two"]
    assert doc["interrupted"]["finished_runs"] == 2
    assert not (out / "report.html").exists()
    assert tagged_processes(tag) == []
    # What the message says to do writes the page.
    done = hilbench("report", str(out))
    assert done.returncode == 0 and (out / "report.html").exists(), done.stderr


def test_idle_cores_sees_cores_that_others_keep_busy() -> None:
    from hilbench.run_pool import cores, idle_cores

    assert 1 <= idle_cores() <= cores()
    hogs = [subprocess.Popen(["sh", "-c", "while :; do :; done"]) for _ in range(cores())]
    try:
        time.sleep(0.3)
        assert idle_cores(0.5) == 1  # every core busy: one run at a time
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def test_idle_cores_does_not_count_the_commands_own_start_up() -> None:
    # A command looks at the machine from its start, while it imports and reads its
    # scenarios: that work keeps a core busy, and it is the command's own, not a load.
    from hilbench.run_pool import CpuSample, cores, cpu_sample, free_cores, idle_cores

    start = CpuSample(idle=1000, total=2000, own_s=0.0, at=0.0)
    # 2 cores for 0.5 s (100 jiffies): the command kept one busy, the other idled.
    assert free_cores(start, CpuSample(1050, 2100, 0.5, 0.5), 2) == 2
    # Both busy, one of them by the command: one is someone else's.
    assert free_cores(start, CpuSample(1000, 2100, 0.5, 0.5), 2) == 1
    # Both busy by others while the command waited.
    assert free_cores(start, CpuSample(1000, 2100, 0.0, 0.5), 2) == 1
    # A process's own CPU above the busy time (clock ticks) counts no more than that.
    assert free_cores(start, CpuSample(1000, 2100, 9.0, 0.5), 4) == 4
    # On the machine: the others' load still counts while the command is busy itself.
    hogs = [subprocess.Popen(["sh", "-c", "while :; do :; done"]) for _ in range(cores())]
    try:
        time.sleep(0.3)
        since = cpu_sample()
        end = time.monotonic() + 0.4
        while time.monotonic() < end:
            pass
        assert idle_cores(since=since) == 1
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


@pytest.mark.parametrize(("runs", "idle", "jobs"), [
    (1, 2, 1), (2, 2, 2), (3, 2, 3), (4, 2, 2), (5, 2, 3), (6, 2, 2), (7, 2, 4),
    (13, 2, 2),  # no count up to 2x the cores fills every round: one per core
    (3, 1, 1), (9, 1, 1), (5, 4, 5), (8, 4, 4), (9, 4, 5), (0, 2, 1), (3, 0, 1),
])
def test_runs_are_spread_so_that_no_round_leaves_a_core_idle(runs, idle, jobs) -> None:
    from hilbench.run_pool import spread

    assert spread(runs, idle) == jobs
