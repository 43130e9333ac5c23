"""End to end in lockstep: the same verdicts as real time, on virtual time.

The real controller binary, FMU, userspace CAN and pty, as in test_e2e_safety.py,
but `--clock lockstep`. Verdicts are compared with the real-time expectations
(the six safety scenarios pass, the passthrough DUT collides, every fault
scenario gets the reference verdict of src/hilbench/faults/README.md) and, for one
safety and one fault scenario, with an actual real-time run of the same scenario.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import can
import pytest
from support import REPO_ROOT, hilbench

from hilbench.faults.table import FAULT_SCENARIOS
from hilbench.lockstep.clock import VIRTUAL_EPOCH_S
from hilbench.protocol.can_codec import WheelchairCan
from hilbench.scenario import BUILTIN_DIR, load_scenario

SAFETY = BUILTIN_DIR / "safety"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="session")
def lockstep_built(bench_built: Path) -> Path:
    """The preload, built if needed (after the rest of the bench)."""
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "src/hilbench/lockstep")], check=True)
    return bench_built



def results(out: Path) -> list[dict]:
    return json.loads((out / "results.json").read_text())["runs"]


def verdicts(run: dict) -> dict[str, bool]:
    return {v["name"]: v["passed"] for v in run["verdicts"]}


def test_six_safety_scenarios_pass_in_lockstep(lockstep_built, tmp_path) -> None:
    out = tmp_path / "out"
    proc = hilbench("run", str(SAFETY), "--clock", "lockstep", "--out", str(out))
    runs = results(out)
    assert len(runs) == 6, proc.stderr
    failing = {r["scenario"]: [v for v in r["verdicts"] if not v["passed"]]
               for r in runs if not r["passed"]}
    assert not failing, f"{failing}\n{proc.stderr}"
    assert proc.returncode == 0
    for r in runs:
        assert r["timing"]["clock"] == "lockstep"
        assert r["timing"]["lockstep"]["escapes"] == 0
        assert r["metrics"]["path_length_m"] > 0.5, r["scenario"]
        assert r["metrics"]["longitudinal_assist_s"] + r["metrics"]["lateral_assist_s"] > 0
        # A run lasts its duration, or ends once its outcome is decided ([end] rule).
        duration = load_scenario(r["scenario_path"]).duration
        assert r["sim_s"] == pytest.approx(duration) or (
            r["sim_s"] < duration and "[end] rule" in r["ended"]), (r["sim_s"], r["ended"])


@pytest.mark.parametrize("path", [SAFETY / "front_left.toml",
                                  FAULT_SCENARIOS / "can_silent_joystick.toml"])
def test_lockstep_gives_the_verdicts_of_a_real_time_run(lockstep_built, tmp_path, path) -> None:
    runs = {}
    for clock in ("realtime", "lockstep"):
        out = tmp_path / clock
        hilbench("run", str(path), "--clock", clock, "--out", str(out))
        (runs[clock],) = results(out)
    real, virtual = runs["realtime"], runs["lockstep"]
    if real["timing"]["degraded"]:
        pytest.skip("the real-time run fell behind real time; its verdicts are not a reference")
    assert verdicts(virtual) == verdicts(real)
    # The same physics: clearance and path agree to what 10 ms of loop phase can change.
    assert virtual["metrics"]["min_clearance_m"] == pytest.approx(
        real["metrics"]["min_clearance_m"], abs=0.03)
    assert virtual["metrics"]["path_length_m"] == pytest.approx(
        real["metrics"]["path_length_m"], abs=0.05)
    assert virtual["wall_s"] < real["wall_s"]


# Every fault scenario's reference verdict in lockstep: tests/faults/test_faults_e2e.py (which
# runs the fault table in lockstep, with the baselines).


def test_passthrough_controller_still_collides_in_lockstep(lockstep_built, tmp_path) -> None:
    passthrough = lockstep_built / "passthrough-dut"
    out = tmp_path / "out"
    proc = hilbench("run", str(SAFETY / "ahead.toml"), str(SAFETY / "behind.toml"),
                    "--clock", "lockstep", "--out", str(out), "--controller",
                    f"{passthrough} --can {{can}} --ultrasonic {{ultrasonic}} --baud {{baud}}")
    assert proc.returncode == 1, proc.stderr
    for r in results(out):
        assert verdicts(r)["collision"] is False, r
        collision = next(v for v in r["verdicts"] if v["name"] == "collision")
        assert collision["data"]["speed"] > 0.05
        assert "COLLISION" in collision["detail"]


def test_dut_that_exits_mid_run_gives_dut_exited_at_its_virtual_time(lockstep_built, tmp_path):
    out = tmp_path / "out"
    dying = f"{sys.executable} -c \"import time; time.sleep(2.0); raise SystemExit(3)\""
    proc = hilbench("run", str(SAFETY / "ahead.toml"), "--clock", "lockstep", "--out", str(out),
                    "--controller", dying)
    assert proc.returncode == 1, proc.stderr
    (run,) = results(out)
    exited = next(v for v in run["verdicts"] if v["name"] == "DUT_EXITED")
    assert "exit status 3" in exited["detail"]
    # Python's time.sleep ran on virtual time: it exited at 2 s to the tick.
    assert exited["data"]["t"] == pytest.approx(2.0, abs=0.011)
    assert run["sim_s"] < 3.0


def test_lockstep_refuses_what_it_cannot_virtualise(tmp_path) -> None:
    proc = hilbench("run", str(SAFETY / "ahead.toml"), "--clock", "lockstep", "--out",
                    str(tmp_path), "--controller", "external")
    assert proc.returncode == 2
    assert "--clock lockstep" in proc.stderr and "external" in proc.stderr


def test_lockstep_refuses_kernel_can_before_anything_runs(tmp_path) -> None:
    # Refused on any machine, with or without kernel CAN: the kernel's socket queues cannot
    # tell when the DUT's frames have all been taken, so virtual time would not be exact.
    proc = hilbench("run", str(SAFETY / "ahead.toml"), "--clock", "lockstep",
                    "--can-backend", "kernel", "--out", str(tmp_path))
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("hilbench: --clock lockstep runs on the userspace CAN only")
    assert "--can-backend userspace" in line
    assert not list(tmp_path.glob("runs/*/can.log"))


def test_dut_that_stops_blocking_mid_run_fails_with_lockstep_escape(lockstep_built, tmp_path):
    # It sleeps on virtual time (so it passes the t = 0 handshake), then spins for ever.
    out = tmp_path / "out"
    spinning = f"{sys.executable} -c \"import time; time.sleep(0.5)\nwhile True: pass\""
    proc = hilbench("run", str(SAFETY / "front_left.toml"), "--clock", "lockstep", "--out",
                    str(out), "--controller", spinning)
    assert proc.returncode == 1, proc.stderr
    (run,) = results(out)
    escape = next(v for v in run["verdicts"] if v["name"] == "lockstep")
    assert not escape["passed"]
    assert "LOCKSTEP_ESCAPE" in escape["detail"] and "busy loop" in escape["detail"]


def test_recordings_do_not_depend_on_machine_load(lockstep_built, tmp_path) -> None:
    # The same fault scenario (delayed CAN frames) on an idle machine and with both cores
    # kept busy by two spinning processes: bit-identical recordings.
    runs = _idle_and_loaded(FAULT_SCENARIOS / "can_delay.toml", tmp_path)
    digests = [[(d / n).read_bytes() for n in ("bus.jsonl", "can.log")] for d in runs]
    assert digests[0] == digests[1]


def _idle_and_loaded(path: Path, tmp_path: Path) -> list[Path]:
    """The run folders of `path` in lockstep on an idle machine and with both cores kept
    busy by two spinning processes."""
    run_dirs = []
    for loaded in (False, True):
        hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(2 if loaded else 0)]
        try:
            out = tmp_path / f"loaded{loaded}"
            proc = hilbench("run", str(path), "--clock", "lockstep", "--out", str(out))
        finally:
            for h in hogs:
                h.kill()
                h.wait()
        assert proc.returncode == 0, proc.stderr
        (run,) = results(out)
        run_dirs.append(Path(run["run_dir"]))
    return run_dirs


def test_every_frame_the_dut_sends_is_recorded_from_its_first(lockstep_built, tmp_path) -> None:
    # The controller sends a MOTOR_COMMAND as soon as it is up, before its first wait. The
    # bench's sockets must be listening by then, whatever the machine's speed: a run that
    # heard it only when the DUT happened to start slowly differed by one frame.
    out = tmp_path / "out"
    proc = hilbench("run", str(SAFETY / "ahead.toml"), "--clock", "lockstep", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    (run,) = results(out)
    run_dir = Path(run["run_dir"])
    stats = dict(f.split("=") for f in (run_dir / "dut.stderr").read_text()
                 .split("wheelchair: stats ", 1)[1].split())
    codec = WheelchairCan()
    logged = list(can.CanutilsLogReader(str(run_dir / "can.log")))
    for name, stat in (("MOTOR_COMMAND", "motor_commands_sent"),
                       ("CONTROLLER_STATUS", "status_sent")):
        frame_id = codec.frame_id(name)
        assert sum(m.arbitration_id == frame_id for m in logged) == int(stats[stat]), name
    assert run["metrics"]["motor_commands"] == int(stats["motor_commands_sent"])
    # ... and the first, sent during its start-up, is dated t = 0.
    motor = codec.frame_id("MOTOR_COMMAND")
    assert next(m for m in logged if m.arbitration_id == motor).timestamp == VIRTUAL_EPOCH_S


def _frames(run_dir: Path) -> list[tuple[str, str]]:
    """can.log as (time, ID#DATA) pairs."""
    return [(line.split()[0], line.split()[2])
            for line in (run_dir / "can.log").read_text().splitlines()]


def test_the_dut_takes_each_frame_before_the_next_one_goes_out(lockstep_built,
                                                               tmp_path) -> None:
    # Every joystick frame sent twice in one step: the DUT must have answered the first
    # copy (a MOTOR_COMMAND) before the second went out, on every run and under any load.
    # The second copy used to race the DUT's answer, so can.log differed from run to run.
    codec = WheelchairCan()
    joystick = f"{codec.frame_id('JOYSTICK_DEMAND'):03X}#"
    command = f"{codec.frame_id('MOTOR_COMMAND'):03X}#"
    recordings = []
    for run_dir in _idle_and_loaded(FAULT_SCENARIOS / "can_duplicate.toml", tmp_path):
        frames = _frames(run_dir)
        pairs = 0
        for i, (t, frame) in enumerate(frames):
            if not frame.startswith(joystick):
                continue
            later = [k for k in range(i + 1, min(i + 8, len(frames))) if frames[k] == (t, frame)]
            if later:
                pairs += 1
                between = [f for _, f in frames[i + 1:later[0]]]
                assert any(f.startswith(command) for f in between), (t, frame, between)
        assert pairs > 100  # the fault is active from t = 3 s of 10
        recordings.append([(run_dir / n).read_bytes() for n in ("bus.jsonl", "can.log")])
    assert recordings[0] == recordings[1]


def test_a_lockstep_run_turns_its_hub_in_its_own_process(lockstep_built, tmp_path,
                                                          monkeypatch) -> None:
    # No hub process (it had to spin a core to answer in time): the runner turns the hub
    # itself, and records what a run on a hub process records.
    import dataclasses

    from hilbench.nodes.dut import REFERENCE_DUT
    from hilbench.runner import RunOptions, run_scenario
    from hilbench.vcan import backend, hubproc

    scenario = dataclasses.replace(load_scenario(SAFETY / "ahead.toml"), duration=4.0)
    in_process = backend.open_can

    def on_a_hub_process(*args, **kwargs):
        return in_process(*args, **{**kwargs, "in_process_hub": False})

    def no_hub_process(*args, **kwargs):
        raise AssertionError("a lockstep run started a hub process")

    runs = {}
    for name, open_can, start_hub in (("process", on_a_hub_process, hubproc.start_hub),
                                      ("local", in_process, no_hub_process)):
        monkeypatch.setattr("hilbench.runner.open_can", open_can)
        monkeypatch.setattr(hubproc, "start_hub", start_hub)
        runs[name] = run_scenario(scenario, RunOptions(
            controller=REFERENCE_DUT, out_dir=tmp_path / name, clock="lockstep"))
        assert runs[name].timing["lockstep"]["escapes"] == 0
    assert "in this process" in runs["local"].timing["can_backend"]["reason"]
    assert "in this process" not in runs["process"].timing["can_backend"]["reason"]
    assert [v.as_dict() for v in runs["local"].verdicts] == \
        [v.as_dict() for v in runs["process"].verdicts]
    for name in ("bus.jsonl", "can.log", "ultrasonic.tlog"):
        assert (Path(runs["local"].run_dir) / name).read_bytes() == \
            (Path(runs["process"].run_dir) / name).read_bytes(), name
