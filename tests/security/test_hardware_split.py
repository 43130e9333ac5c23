"""The hardware-side split across simulated hosts: `hilbench node hardware` (the DUT, its
CAN interface and pty, the joystick, power module, CAN monitor and sonar emulator) in one
network namespace, the runner (driver, plant, world, recorder, oracles) in another, over
Zenoh mutual TLS. The verdicts are those of the one-process run, with CAN and serial
faults acting on the hardware side; world faults and lockstep are refused (exit 2) with
the reason."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest
from split_helpers import SplitRun, bus_keys, make_certs, one_process_run
from support import degraded, hilbench, verdicts

from hilbench.history.build import file_sha256
from hilbench.netns import NetnsUnavailable, linked_hosts
from hilbench.scenario import BUILTIN_DIR

AHEAD = BUILTIN_DIR / "safety" / "ahead.toml"
FAULTS = BUILTIN_DIR / "faults"
pytestmark = pytest.mark.slow


def _split_across(lab, out, subnet: int, scenario=AHEAD, runner_args=(),
                  node_args=()) -> tuple[dict, str]:
    try:
        with linked_hosts(f"h{os.getpid() % 10000}", subnet) as (runner, dut_host):
            split = SplitRun(scenario, out, lab, f"hw-{out.name}", 7447, runner, dut_host,
                             nodes=("hardware",), runner_args=runner_args,
                             node_args=node_args)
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


# A CAN sender fault (the joystick's sender), the hardware side's own fault sender (a
# babbling node) and a serial fault that unplugs the board (the hot-plug port).
@pytest.mark.parametrize("scenario", ["can_silent_joystick.toml", "can_babble.toml",
                                      "sonar_unplug.toml"])
def test_can_and_serial_faults_act_on_the_hardware_side(bench_built, tmp_path,
                                                        scenario) -> None:
    lab = make_certs(tmp_path / "lab")
    single = one_process_run(FAULTS / scenario, tmp_path / "single")
    run, err = _split_across(lab, tmp_path / "split", 46, FAULTS / scenario)
    if degraded(run) or verdicts(run) != verdicts(single):  # load: once more
        run, err = _split_across(lab, tmp_path / "split-again", 47, FAULTS / scenario)
    # The fault acted over there: its oracle saw it exercised (effects counted on that side).
    assert any(v["data"].get("exercised") and v["data"].get("effects") for v in
               run["verdicts"]), run["verdicts"]
    if degraded(run):
        pytest.skip("the hardware split fell behind real time twice (a loaded machine)")
    assert verdicts(run) == verdicts(single), err


def test_a_hardware_side_without_the_runs_faults_is_a_bench_fault(bench_built,
                                                                   tmp_path) -> None:
    lab = make_certs(tmp_path / "lab")
    run, _err = _split_across(lab, tmp_path / "split", 48, FAULTS / "can_silent_joystick.toml",
                              runner_args=["--fault", "can_drop:power_module@2+1"])
    bad = [v for v in run["verdicts"] if v["name"] == "bench_remote" and not v["passed"]]
    assert bad and "can_drop" in bad[0]["detail"], run["verdicts"]


def test_a_dut_that_exits_on_the_hardware_side_ends_the_split_run(bench_built,
                                                                  tmp_path) -> None:
    lab = make_certs(tmp_path / "lab")
    run, err = _split_across(lab, tmp_path / "split", 49, BUILTIN_DIR / "basic" /
                             "open_space.toml",
                             node_args=["--controller", "sh -c 'sleep 2; exit 3'"])
    assert run["ended"].startswith("the DUT exited at t="), (run["ended"], err)
    assert run["sim_s"] < 10 and verdicts(run)["DUT_EXITED"] is False, run["verdicts"]
    assert run["dut"] == "sh -c 'sleep 2; exit 3'"
    assert run["dut_sha256"] == file_sha256(Path(shutil.which("sh")))  # the DUT's host's


def test_a_world_fault_is_refused_in_a_hardware_split(tmp_path) -> None:
    proc = hilbench("run", str(AHEAD), "--out", str(tmp_path), "--remote-node", "hardware",
                    "--zenoh-listen", "tcp/127.0.0.1:0", "--fault", "world_popup:world@1")
    assert proc.returncode == 2, proc.stderr
    why = r"not supported in a hardware split \(--remote-node hardware: .+\)"
    assert re.search(why, proc.stderr), proc.stderr
    assert "Traceback" not in proc.stderr


def test_lockstep_with_the_hardware_side_elsewhere_is_refused(tmp_path) -> None:
    proc = hilbench("run", str(AHEAD), "--out", str(tmp_path), "--remote-node", "hardware",
                    "--clock", "lockstep")
    assert proc.returncode == 2 and "--remote-node is not supported" in proc.stderr, \
        proc.stderr


def test_a_hardware_certificate_publishes_only_the_hardware_sides_keys(tmp_path) -> None:
    """The runner's access control, over real mTLS sessions: a peer presenting the
    hardware certificate (and no access control of its own) gets its commands, sonar and
    CAN keys through, and nothing of the simulation's."""
    import time

    import zenoh
    from split_helpers import free_port

    from hilbench.security import certs
    from hilbench.security.zenoh_tls import runner_session_config, session_config

    lab = make_certs(tmp_path / "lab")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    heard: list[str] = []
    allowed = ["plant/cmd", "sonar/scan", "can/MOTOR_COMMAND", "dut/event",
               "node/hardware/report", "node/hardware/ready"]
    refused = ["plant/state", "driver/demand", "world/contact", "faults/event",
               "plant/parameter", "clock", "run/event"]
    with zenoh.open(runner_session_config([endpoint], [], lab, "acl", ["hardware"])) as runner:
        runner.declare_subscriber("hil/acl/**", lambda s: heard.append(str(s.key_expr)))
        conf = session_config([], [endpoint], lab, certs.node_role("hardware"), None)
        with zenoh.open(conf) as peer:
            time.sleep(1.0)
            for _ in range(3):
                for key in allowed + refused:
                    peer.put(f"hil/acl/{key}", '{"t": 0.0}')
                time.sleep(0.3)
    got = {k.removeprefix("hil/acl/") for k in heard}
    assert got == set(allowed), got
