"""`hilbench replay`: a recorded run's demands, played against a controller again."""

from __future__ import annotations

import json
import subprocess
import tomllib
from pathlib import Path

import pytest
from recorded_runs import records
from support import HILBENCH, REPO_ROOT

from hilbench.drivers import DriverSpecError, DriverView, Limits, make_driver
from hilbench.recording.bus_log import load_series
from hilbench.recording.replay import (
    ReplayError,
    dumps_toml,
    recorded_demands,
    write_replay_scenario,
)
from hilbench.scenario import load_scenario


def _view(t: float) -> DriverView:
    return DriverView(t=t, x=0.0, y=0.0, heading=0.0, v=0.0, w=0.0)


# --- the replay driver --------------------------------------------------------------------

def test_replay_holds_each_sample_until_the_next() -> None:
    d = make_driver({"model": "replay", "samples": [[0.5, 0.2, 0.0], [1.0, 0.3, -0.1]]},
                    seed=0, limits=Limits())
    assert [d.demand(_view(t)) for t in (0.0, 0.5, 0.7, 1.0, 5.0)] == [
        (0.0, 0.0), (0.2, 0.0), (0.2, 0.0), (0.3, -0.1), (0.3, -0.1)]


def test_replay_spec_errors_name_the_sample() -> None:
    with pytest.raises(DriverSpecError, match=r"driver\.samples\[1\]: must be \[t, v_d, w_d\]"):
        make_driver({"model": "replay", "samples": [[0, 0, 0], [1, 0]]}, seed=0,
                    limits=Limits())
    with pytest.raises(DriverSpecError, match=r"driver\.samples\[1\]: t = 0.5 is before"):
        make_driver({"model": "replay", "samples": [[1, 0, 0], [0.5, 0, 0]]}, seed=0,
                    limits=Limits())
    with pytest.raises(DriverSpecError, match=r"driver\.samples: is required"):
        make_driver({"model": "replay"}, seed=0, limits=Limits())


def test_toml_writer_round_trips_a_scenario_table() -> None:
    table = {"name": "x \"q\"", "duration": 3.5, "seed": 2,
             "chair": {"x": 1.0, "parameters": {"tau_v": 0.4}},
             "world": {"obstacles": [{"type": "circle", "x": 1, "y": 2.5, "radius": 0.5},
                                     {"type": "wall", "from": [0, 0], "to": [1, 0]}]},
             "driver": {"model": "replay", "samples": [[0.0, 0.1, -0.2]]},
             "expect": {"collision": False, "goal": {"x": 1.0, "y": 0.0}}}
    assert tomllib.loads(dumps_toml(table)) == table


def test_a_folder_that_is_not_a_run_is_refused(tmp_path: Path) -> None:
    (tmp_path / "runs" / "r").mkdir(parents=True)
    (tmp_path / "runs" / "r" / "bus.jsonl").write_text('{"key":"clock","p":{"t":0}}\n')
    with pytest.raises(ReplayError, match=r"results\.json: not found"):
        write_replay_scenario(tmp_path / "runs" / "r", tmp_path / "s")
    (tmp_path / "results.json").write_text('{"version": 1, "runs": []}')
    with pytest.raises(ReplayError, match="no record for run folder r"):
        write_replay_scenario(tmp_path / "runs" / "r", tmp_path / "s")
    (tmp_path / "results.json").write_text(json.dumps({"version": 1, "runs": [
        {"run_dir": "x/runs/r", "scenario_path": "nowhere.toml", "seed": 0}]}))
    with pytest.raises(ReplayError, match=r"nowhere\.toml"):
        write_replay_scenario(tmp_path / "runs" / "r", tmp_path / "s")


# --- against recorded runs ----------------------------------------------------------------

def _run(out: Path, name: str) -> Path:
    return next(p for p in (out / "runs").iterdir() if p.name.startswith(name))


@pytest.mark.slow
def test_replay_scenario_keeps_the_world_and_carries_the_recorded_demands(
        runs_out: Path, tmp_path: Path) -> None:
    run = _run(runs_out, "slalom")
    path = write_replay_scenario(run, tmp_path)
    replay = load_scenario(path)
    original = load_scenario(records(runs_out)["slalom"]["scenario_path"])
    assert replay.name == "slalom-replay"
    assert replay.obstacles == original.obstacles and replay.expect == original.expect
    assert replay.driver["model"] == "replay"
    assert replay.driver["samples"] == recorded_demands(run)


@pytest.mark.slow
def test_replay_against_another_build_reproduces_the_same_demands(
        runs_out: Path, tmp_path: Path, bench_built: Path) -> None:
    # The recording was made with the reference controller; replay it on the passthrough.
    run = _run(runs_out, "slalom")
    controller = (f"{bench_built / 'passthrough-dut'} --can {{can}} --ultrasonic "
                  "{ultrasonic} --baud {baud}")
    out = tmp_path / "replayed"
    done = subprocess.run([*HILBENCH, "replay", str(run), "--controller", controller,
                           "--out", str(out)], cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode in (0, 1), done.stderr
    record = json.loads((out / "results.json").read_text())["runs"][0]
    assert record["scenario"] == "slalom-replay"
    assert (out / "report.html").is_file()
    before = {round(p["t"], 3): (p["v_d"], p["w_d"]) for p in
              load_series(run)["driver/demand"]}
    after = {round(p["t"], 3): (p["v_d"], p["w_d"]) for p in
             load_series(out / "runs" / Path(record["run_dir"]).name)["driver/demand"]}
    # The same 20 ms grid of sim time. The passthrough may crash where the reference did
    # not, and a collision ends a run a second later: compare what both runs lived through.
    common = sorted(before.keys() & after.keys())
    assert len(common) >= 0.95 * len(after) and len(common) >= 100
    assert [after[t] for t in common] == [before[t] for t in common]
    # The new build really drove differently: the passthrough never assists.
    replayed = load_series(out / "runs" / Path(record["run_dir"]).name)
    flags = {f["signals"]["lateral_assist"] for f in replayed["can/MOTOR_COMMAND"]}
    assert flags == {0.0}


def test_replay_of_a_missing_folder_exits_2(tmp_path: Path) -> None:
    done = subprocess.run([*HILBENCH, "replay", str(tmp_path / "nope"), "--controller",
                           "external"], cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2
    assert "neither a run folder" in done.stderr
