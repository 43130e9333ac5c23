"""End to end: the real controller binary, the real FMU, userspace CAN, ptys, Zenoh.

The safety suite runs twice: in lockstep (deterministic, every verdict strict) and in
real time (what the bench is for). A real-time run the bench itself marks
TIMING_DEGRADED (it fell behind the wall clock: a loaded CI machine, or a VM that
stalls everything for ~80 ms now and then, as seen here) is not evidence either way,
so such a run is repeated, up to twice; it must then be trustworthy.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support import HILBENCH, REPO_ROOT, hilbench

from hilbench.scenario import BUILTIN_DIR

SAFETY = BUILTIN_DIR / "safety"
pytestmark = pytest.mark.slow



def results(out: Path) -> list[dict]:
    return json.loads((out / "results.json").read_text())["runs"]


def verdicts(run: dict) -> dict[str, bool]:
    return {v["name"]: v["passed"] for v in run["verdicts"]}


def degraded(run: dict) -> bool:
    return bool(run["timing"].get("degraded"))


RETRIES = 2


def rerun_degraded(runs: list[dict], out: Path, *extra: str) -> list[dict]:
    """Repeat (up to RETRIES times) each real-time run the bench marked timing-degraded."""
    fixed = []
    for i, r in enumerate(runs):
        for attempt in range(RETRIES):
            if not degraded(r):
                break
            again = out.parent / f"{out.name}-again{i}-{attempt}"
            hilbench("run", r["scenario_path"], "--out", str(again), *extra)
            (r,) = results(again)
        assert not degraded(r), (f"{r['scenario']} fell behind real time "
                                 f"{RETRIES + 1} times: {r['timing']['lateness_ms']}")
        fixed.append(r)
    return fixed


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_reference_controller_passes_all_six_safety_scenarios(bench_built, tmp_path,
                                                              clock: str) -> None:
    out = tmp_path / "out"
    proc = hilbench("run", str(SAFETY), "--out", str(out), "--junit", str(tmp_path / "j.xml"),
                    "--clock", clock)
    runs = results(out)
    assert len(runs) == 6, proc.stderr
    assert (tmp_path / "j.xml").read_text().count("<testcase") == 6
    if clock == "realtime":
        runs = rerun_degraded(runs, out)
    failing = {r["scenario"]: [v for v in r["verdicts"] if not v["passed"]]
               for r in runs if not r["passed"]}
    assert not failing, f"{failing}\n{proc.stderr}"
    for r in runs:
        # The chair really drove toward the cylinder and the controller really assisted.
        assert r["metrics"]["path_length_m"] > 0.5, r["scenario"]
        assert r["metrics"]["longitudinal_assist_s"] + r["metrics"]["lateral_assist_s"] > 0
        assert (Path(r["run_dir"]) / "can.log").stat().st_size > 0


# The passthrough DUT's collisions: tests/lockstep/test_lockstep_e2e.py (in lockstep; a 16 s
# real-time twin here showed nothing more).


def test_dut_that_exits_mid_run_gives_dut_exited(bench_built, tmp_path) -> None:
    out = tmp_path / "out"
    dying = f"{sys.executable} -c \"import time; time.sleep(2.0); raise SystemExit(3)\""
    proc = hilbench("run", str(SAFETY / "ahead.toml"), "--out", str(out), "--controller", dying)
    assert proc.returncode == 1, proc.stderr
    (run,) = results(out)
    exited = next(v for v in run["verdicts"] if v["name"] == "DUT_EXITED")
    assert exited["passed"] is False
    assert "exit status 3" in exited["detail"]
    assert 1.5 <= exited["data"]["t"] <= 4.0
    assert run["sim_s"] < 10.0  # the run ended shortly after the DUT died


def test_missing_dut_command_exits_2(tmp_path) -> None:
    proc = hilbench("run", str(SAFETY / "ahead.toml"), "--out", str(tmp_path),
                    "--controller", "/nonexistent/controller --can {can}")
    assert proc.returncode == 2
    assert "/nonexistent/controller" in proc.stderr and "not found" in proc.stderr


def test_invalid_scenario_exits_2_naming_the_field(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('duration = 5\n[driver]\nmodel = "keypress"\n[world]\n'
                   'obstacles = [{ type = "circle", x = 1, y = 0, radius = -2 }]\n')
    proc = hilbench("run", str(bad), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and "world.obstacles[0].radius" in proc.stderr


def test_two_scenarios_of_one_name_are_refused_before_running(tmp_path) -> None:
    # Both would record into runs/ahead-seed<N>: refused up front, naming both files.
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "ahead.toml").write_text((SAFETY / "ahead.toml").read_text())
    a, b = tmp_path / "a" / "ahead.toml", tmp_path / "b" / "ahead.toml"
    proc = hilbench("run", str(a), str(b), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert str(a) in proc.stderr and str(b) in proc.stderr and "name" in proc.stderr
    assert not (tmp_path / "o" / "runs").exists()


def test_same_scenario_twice_side_by_side(bench_built, tmp_path) -> None:
    # In lockstep: two runs at once on two cores, each with its own namespace and clock.
    procs = [subprocess.Popen([*HILBENCH, "run", str(SAFETY / "ahead.toml"), "--clock",
                               "lockstep", "--out", str(tmp_path / f"o{i}")], cwd=REPO_ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    a, b = (results(tmp_path / f"o{i}")[0] for i in range(2))
    assert a["run_id"] != b["run_id"]
    # Each run saw only its own traffic (checked below) and judged it the same way.
    assert a["passed"] and b["passed"], outs
    assert verdicts(a) == verdicts(b) and a["metrics"] == b["metrics"]
    # Each run saw only its own traffic: one joystick stream, about 50 frames a second.
    for r in (a, b):
        joy = (Path(r["run_dir"]) / "can.log").read_text().count(" 101#")
        assert 0.8 * 50 * r["sim_s"] <= joy <= 1.2 * 50 * r["sim_s"], joy


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _split_run(scenario: Path, out: Path) -> tuple[dict, str]:
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    run_id = f"split-{os.getpid()}-{out.name}"
    runner = subprocess.Popen(
        [*HILBENCH, "run", str(scenario), "--out", str(out),
         "--zenoh-listen", endpoint, "--remote-node", "plant", "--run-id", run_id],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    node = subprocess.Popen(
        [*HILBENCH, "node", "plant", "--scenario", str(scenario), "--run-id", run_id,
         "--connect", endpoint, "--out", str(out.parent / f"{out.name}-node")],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _r_out, r_err = runner.communicate(timeout=600)
    _n_out, n_err = node.communicate(timeout=60)
    assert node.returncode == 0, n_err
    (split,) = results(out)
    return split, r_err


def test_nodes_split_across_two_processes_give_the_same_verdicts(bench_built, tmp_path) -> None:
    scenario = SAFETY / "ahead.toml"
    hilbench("run", str(scenario), "--out", str(tmp_path / "single"))
    (single,) = rerun_degraded(results(tmp_path / "single"), tmp_path / "single")
    split, err = _split_run(scenario, tmp_path / "split")
    if degraded(split):  # not evidence either way: once more
        split, err = _split_run(scenario, tmp_path / "split-again")
        assert not degraded(split), f"the split run fell behind real time twice: {err}"
    assert any(k.startswith("plant/") for k in (Path(split["run_dir"]) / "bus.jsonl")
               .read_text()[:20000].split('"key":"')[1:] for k in [k.split('"')[0]])
    assert verdicts(split) == verdicts(single), err


def test_transparency_in_open_space(bench_built, tmp_path) -> None:
    out = tmp_path / "out"
    hilbench("run", str(BUILTIN_DIR / "basic" / "open_space.toml"), "--clock", "lockstep",
             "--out", str(out))
    (run,) = results(out)
    transparency = next(v for v in run["verdicts"] if v["name"] == "transparency")
    assert transparency["passed"], transparency
    assert transparency["data"]["checked"] > 300  # it really judged most of the run
    assert run["passed"], run["verdicts"]
