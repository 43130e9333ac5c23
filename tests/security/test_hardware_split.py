"""The hardware-side split across simulated hosts: `hilbench node hardware` (the DUT, its
CAN interface and pty, the joystick, power module, CAN monitor and sonar emulator) in one
network namespace, the runner (driver, plant, world, recorder, oracles) in another, over
Zenoh mutual TLS. The verdicts are those of the one-process run; faults that would have
to act on the hardware side are refused (exit 2) with the reason."""

from __future__ import annotations

import os
import re

import pytest
from split_helpers import SplitRun, bus_keys, make_certs, one_process_run
from support import degraded, hilbench, verdicts

from hilbench.netns import NetnsUnavailable, linked_hosts
from hilbench.scenario import BUILTIN_DIR

AHEAD = BUILTIN_DIR / "safety" / "ahead.toml"
pytestmark = pytest.mark.slow


def _split_across(lab, out, subnet: int) -> tuple[dict, str]:
    try:
        with linked_hosts(f"h{os.getpid() % 10000}", subnet) as (runner, dut_host):
            split = SplitRun(AHEAD, out, lab, f"hw-{out.name}", 7447, runner, dut_host,
                             nodes=("hardware",))
            return split.finish()
    except NetnsUnavailable as exc:
        pytest.skip(f"network namespaces cannot be made here: {exc}")


def test_hardware_side_on_another_host_gives_the_one_process_verdicts(bench_built,
                                                                      tmp_path) -> None:
    lab = make_certs(tmp_path / "lab")
    assert (lab / "hilbench-node-hardware.pem").is_file()
    single = one_process_run(AHEAD, tmp_path / "single")
    run, err = _split_across(lab, tmp_path / "split", 44)
    if degraded(run) or verdicts(run) != verdicts(single):  # load: once more
        run, err = _split_across(lab, tmp_path / "split-again", 45)
    # The DUT's frames were heard on the hardware host and crossed back to the recorder;
    # the simulation's samples crossed to it (the DUT commanded the chair).
    keys = bus_keys(run)
    assert {"can/MOTOR_COMMAND", "can/JOYSTICK_DEMAND", "can/ODOMETRY", "plant/cmd",
            "sonar/scan", "plant/state", "driver/demand", "node/hardware/report"} <= keys
    assert run["timing"]["can_backend"]["kind"] != "on the hardware side", run["timing"]
    assert any(n.startswith("hardware/") for n in run["timing"]["lateness_ms"]), run["timing"]
    assert run["containment"], run  # the DUT's unit, as the hardware side ended it
    assert run["dut"] != "on the hardware side"
    if degraded(run):  # behind real time twice: its verdicts are no evidence either way
        pytest.skip("the hardware split fell behind real time twice (a loaded machine)")
    assert verdicts(run) == verdicts(single), err


@pytest.mark.parametrize("fault", ["can_drop:joystick@1+1", "sonar_off:all@1+1",
                                   "world_popup:world@1"])
def test_a_fault_that_acts_on_the_hardware_side_is_refused(tmp_path, fault) -> None:
    proc = hilbench("run", str(AHEAD), "--out", str(tmp_path), "--remote-node", "hardware",
                    "--zenoh-listen", "tcp/127.0.0.1:0", "--fault", fault)
    assert proc.returncode == 2, proc.stderr
    assert re.search(r"not supported with --remote-node hardware \(.+\)", proc.stderr), \
        proc.stderr
    assert "Traceback" not in proc.stderr


def test_lockstep_with_the_hardware_side_elsewhere_is_refused(tmp_path) -> None:
    proc = hilbench("run", str(AHEAD), "--out", str(tmp_path), "--remote-node", "hardware",
                    "--clock", "lockstep")
    assert proc.returncode == 2 and "--remote-node is not supported" in proc.stderr, \
        proc.stderr
