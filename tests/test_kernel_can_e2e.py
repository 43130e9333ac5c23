"""The reference controller through the bench on kernel vcan, alone and side by side.

`kernel_can`: where this kernel has no CAN these run in the guest kernel.
Short scenarios (4 s: a cylinder close ahead, and open space) keep the
emulated guest's share of the suite small. What is checked:

* solo runs on the kernel and on the userspace hub give the same verdicts;
  on an emulated CPU timing is not judged (no timing verdict at all);
* two `hilbench run` processes at once and a `hilbench campaign --workers 2`,
  all on the kernel's vcan0: each run hears no frame of another (every DUT
  frame in its can.log is one its own DUT says it sent, and its power module
  took exactly those), with the solo runs' verdicts.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections import Counter
from pathlib import Path
from typing import Any

import can
import pytest
from support import HILBENCH, REPO_ROOT

from hilbench.emulation import emulated_cpu
from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.protocol.can_codec import WheelchairCan
from hilbench.runner import RunOptions, run_scenario
from hilbench.scenario import BUILTIN_DIR, load_scenario

pytestmark = [pytest.mark.kernel_can, pytest.mark.slow]

SCENARIOS = {"cylinder_near": REPO_ROOT / "src/hilbench/campaigns/scenarios/cylinder_near.toml",
             "open_space": BUILTIN_DIR / "basic" / "open_space.toml"}
DURATION_S = 4.0
#: The joystick node sends 50 frames a second: a second joystick on the bus would double it.
JOYSTICK_HZ = 50


def _verdicts(record: dict[str, Any]) -> dict[str, bool]:
    return {v["name"]: v["passed"] for v in record["verdicts"]}


def _check_own_frames_only(record: dict[str, Any]) -> None:
    """Zero frames from another run: no more of the DUT's frames in can.log than its own
    DUT says it sent. (A few fewer: in real time the DUT is still sending for a moment
    after the bench has stopped listening.)"""
    run_dir = Path(record["run_dir"])
    stats = dict(f.split("=") for f in (run_dir / "dut.stderr").read_text()
                 .split("wheelchair: stats ", 1)[1].split())
    codec = WheelchairCan()
    counts = Counter(m.arbitration_id for m in can.CanutilsLogReader(str(run_dir / "can.log")))
    for name, stat in (("MOTOR_COMMAND", "motor_commands_sent"),
                       ("CONTROLLER_STATUS", "status_sent")):
        sent, heard = int(stats[stat]), counts[codec.frame_id(name)]
        assert 0 <= sent - heard <= max(10, sent // 10), (record["scenario"], name, sent, heard)
    module = record["timing"]["nodes"]["power_module"]
    assert module["accepted"] + module["rejected"] <= int(stats["motor_commands_sent"])
    joystick = counts[codec.frame_id("JOYSTICK_DEMAND")]
    assert joystick <= 1.2 * JOYSTICK_HZ * record["sim_s"], joystick


def _check_kernel_record(record: dict[str, Any]) -> None:
    backend = record["timing"]["can_backend"]
    assert backend["kind"] == "kernel" and backend["isolated"], backend
    _check_own_frames_only(record)
    if emulated_cpu():
        assert record["timing"]["judged"] is False
        assert "emulated CPU" in record["timing"]["not_judged"]
        assert "timing" not in _verdicts(record), "timing judged on an emulated CPU"


def _scenario_file(tmp: Path, name: str) -> Path:
    """The scenario cut to DURATION_S, as `hilbench run` takes it."""
    text = SCENARIOS[name].read_text()
    lines = [f"duration = {DURATION_S}" if ln.startswith("duration =") else ln
             for ln in text.splitlines()]
    path = tmp / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def solo(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], dict[str, Any]]:
    """Each scenario alone on each backend (in this process: one interpreter start)."""
    tmp = tmp_path_factory.mktemp("solo")
    records = {}
    for backend in ("kernel", "userspace"):
        for name in SCENARIOS:
            scenario = load_scenario(_scenario_file(tmp, name))
            result = run_scenario(scenario, RunOptions(controller=REFERENCE_DUT,
                                                       out_dir=tmp / backend,
                                                       can_backend=backend))
            records[backend, name] = result.as_record()
    return records


def test_solo_runs_on_kernel_and_hub_give_the_same_verdicts(solo) -> None:
    for name in SCENARIOS:
        kernel, hub = solo["kernel", name], solo["userspace", name]
        _check_kernel_record(kernel)
        assert hub["timing"]["can_backend"]["kind"] == "userspace"
        assert _verdicts(kernel) == _verdicts(hub), name
        assert kernel["passed"], kernel["verdicts"]


def test_two_runs_at_once_on_kernel_vcan0_hear_nothing_of_each_other(solo, tmp_path) -> None:
    procs = []
    for name in SCENARIOS:
        procs.append(subprocess.Popen(
            [*HILBENCH, "run", str(_scenario_file(tmp_path, name)), "--can-backend", "kernel",
             "--out", str(tmp_path / name)], cwd=REPO_ROOT, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True))
        time.sleep(3.0)  # the second starts while the first is under way
    for proc in procs:
        _out, err = proc.communicate(timeout=900)
        assert proc.returncode == 0, err
    for name in SCENARIOS:
        (record,) = json.loads((tmp_path / name / "results.json").read_text())["runs"]
        _check_kernel_record(record)
        assert _verdicts(record) == _verdicts(solo["kernel", name]), name


def test_campaign_with_two_workers_on_kernel(solo, tmp_path) -> None:
    spec = tmp_path / "pair.toml"
    spec.write_text(
        'name = "kernel-pair"\nseed = 1\n'
        f"scenarios = {json.dumps([str(p) for p in SCENARIOS.values()])}\n"
        'seeds = [1]\ndrivers = ["scenario"]\n'
        f"[run]\nduration = {DURATION_S}\n[design]\ntype = \"grid\"\nbudget = 2\nbaseline = true\n")
    out = tmp_path / "campaign"
    proc = subprocess.run([*HILBENCH, "campaign", str(spec), "--workers", "2", "--out",
                           str(out)], cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    records = [json.loads(p.read_text())["runs"][0] for p in out.glob("runs/*/results.json")]
    assert sorted(r["scenario"] for r in records) == sorted(SCENARIOS)
    for record in records:
        _check_kernel_record(record)
        assert _verdicts(record) == _verdicts(solo["kernel", record["scenario"]])
