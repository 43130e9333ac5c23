"""`--ultrasonic simavr`: the ring board's own ATmega2560 firmware on simavr as the run's node.

The runs are short (4 s) scenarios against the reference controller: a cylinder ahead
in sensor 0's beam. Lockstep runs must repeat bit for bit; the readings the firmware
reports must be the bench's ray cast at the trigger to within the board's +-1 cm; echo-pin
faults must show in what the firmware itself reports.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import shutil
from pathlib import Path

import pytest
from support import cylinder_ahead, hilbench

from hilbench.nodes.simavr_ring import pose_at
from hilbench.resources import RING_IMAGE_PATH, RING_SIMAVR_PATH

pytestmark = pytest.mark.skipif(
    not (RING_SIMAVR_PATH.is_file() and RING_IMAGE_PATH.is_file()),
    reason="ring_simavr or the AVR image not built (needs gcc-avr and libsimavr-dev; `make`)")

SCENARIO = cylinder_ahead(2.0, 4, press_at=1.0,
                          description="cylinder 1.2 m ahead, driving at it slowly")


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "ahead_short.toml"
    path.write_text(SCENARIO)
    return path


def _run(scenario: Path, out: Path, *args: str) -> dict:
    proc = hilbench("run", str(scenario), "--ultrasonic", "simavr", "--out", str(out), *args,
                    timeout=400)
    assert proc.returncode in (0, 1), proc.stderr
    (run,) = json.loads((out / "results.json").read_text())["runs"]
    return run


def _scans(run: dict) -> list[dict]:
    lines = (Path(run["run_dir"]) / "bus.jsonl").read_text().splitlines()
    return [s["p"] for s in map(json.loads, lines) if s.get("key") == "sonar/scan"]


def _digest(run: dict) -> dict[str, str]:
    d = Path(run["run_dir"])
    return {name: hashlib.sha256((d / name).read_bytes()).hexdigest()
            for name in ("bus.jsonl", "can.log", "ultrasonic.tlog")}


def test_pose_is_carried_along_an_arc() -> None:
    state = {"t": 1.0, "x": 0.5, "y": -0.2, "heading": 0.3, "v": 0.4, "w": 0.8}
    x, y, h = 0.5, -0.2, 0.3
    n = 100_000
    for _ in range(n):  # the same motion in tiny Euler steps over 25 ms
        x += 0.4 * math.cos(h) * 0.025 / n
        y += 0.4 * math.sin(h) * 0.025 / n
        h += 0.8 * 0.025 / n
    got = pose_at(state, 1.025)
    assert got == pytest.approx((x, y, h), abs=1e-7)
    assert pose_at(state, 1.0) == (0.5, -0.2, 0.3)
    back = pose_at({**state, "w": 0.0}, 0.99)  # straight, 10 ms back
    assert back == pytest.approx((0.5 - 0.004 * math.cos(0.3), -0.2 - 0.004 * math.sin(0.3), 0.3))


def test_bad_image_is_bad_input(tmp_path: Path, scenario: Path) -> None:
    hexfile = tmp_path / "ring.hex"
    hexfile.write_text(":00000001FF\n")
    for spec, words in ((f"simavr:{tmp_path / 'none.elf'}", "no image"),
                        (f"simavr:{hexfile}", "not an ELF")):
        proc = hilbench("run", str(scenario), "--ultrasonic", spec, "--out", str(tmp_path))
        assert proc.returncode == 2, proc.stderr
        assert words in proc.stderr and "Traceback" not in proc.stderr


def test_lockstep_runs_repeat_bit_for_bit_and_read_the_ray_cast(tmp_path: Path,
                                                                 scenario: Path) -> None:
    runs = [_run(scenario, tmp_path / f"o{i}", "--clock", "lockstep") for i in range(2)]
    assert _digest(runs[0]) == _digest(runs[1])
    run = runs[0]
    assert run["passed"], [v for v in run["verdicts"] if not v["passed"]]
    figures = run["timing"]["nodes"]["ultrasonic"]
    assert figures["mode"] == "stepped"
    assert figures["avr_cycles"] >= 4 * 16_000_000
    assert figures["avr_baud"] == 222222  # UBRR 8 with U2X: 230400 -3.5 %
    scans = _scans(run)
    # A scan every 50 ms from the firmware's own schedule (time_boot_ms), 12 readings each.
    boots = [s["time_boot_ms"] for s in scans]
    assert len(scans) >= 70 and all(b - a == 50 for a, b in itertools.pairwise(boots))
    in_range = [(s["d"][0], s["truth"][0]) for s in scans if s["truth"][0] is not None
                and s["truth"][0] < 2.6]
    assert len(in_range) >= 60
    # The firmware's reading of an echo timed from the ray cast: within its +-1 cm.
    assert all(d is not None and abs(d - truth) <= 0.015 for d, truth in in_range), in_range
    # The cylinder came nearer while the chair drove: the readings follow the motion.
    assert in_range[-1][1] < in_range[0][1] - 0.2
    assert all(s["d"][6] is None and s["q"][6] == 100 for s in scans)  # nothing behind


def test_echo_pin_faults_show_in_what_the_firmware_reports(tmp_path: Path,
                                                           scenario: Path) -> None:
    run = _run(scenario, tmp_path / "f", "--clock", "lockstep",
               "--fault", "sonar_off:sensor0@1.5+1", "--fault", "sonar_stuck:sensor6@1+2,value=1.0",
               "--fault", "sonar_garbage:stream@3+0.8,rate=0.5")
    scans = _scans(run)
    # Which trigger a scan's readings came from: the scan starts at time_boot_ms.
    during_off = [s for s in scans if 1.55 <= s["time_boot_ms"] / 1000 <= 2.4]
    assert during_off and all(s["q"][0] == 1 and s["d"][0] is None for s in during_off)
    before = [s for s in scans if 0.5 <= s["time_boot_ms"] / 1000 <= 1.4]
    assert before and all(s["q"][0] == 100 and s["d"][0] is not None for s in before)
    stuck = [s for s in scans if 1.05 <= s["time_boot_ms"] / 1000 <= 2.9]
    assert stuck and all(s["d"][6] == pytest.approx(1.0, abs=0.015) for s in stuck)
    assert all(s["truth"][6] is None for s in stuck)
    verdicts = {v["name"]: v for v in run["verdicts"]}
    assert verdicts["fault0:sonar_off:sensor0"]["data"]["exercised"] is not False
    # Junk between the firmware's frames on the line: the controller rides it out.
    garbage = verdicts["fault2:sonar_garbage:stream"]
    assert garbage["passed"], garbage
    assert verdicts["dut_alive"]["passed"], verdicts["dut_alive"]
    lines = (Path(run["run_dir"]) / "bus.jsonl").read_text().splitlines()
    off = [s["p"] for s in map(json.loads, lines) if s.get("key") == "faults/event"
           and s["p"].get("event") == "off" and s["p"].get("index") == 2]
    assert off and off[0]["effects"] > 0  # junk bursts really went onto the line


@pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="avr-gcc not installed")
def test_real_time_run_paces_the_avr_on_the_wall_clock(tmp_path: Path, scenario: Path) -> None:
    run = _run(scenario, tmp_path / "rt")
    figures = run["timing"]["nodes"]["ultrasonic"]
    assert figures["mode"] == "paced"
    # Paced to the wall clock: never ahead of it (a loaded machine may leave it behind).
    assert 0.3 * 4 * 16e6 <= figures["avr_cycles"] <= 4.05 * 16e6
    assert figures["bytes_written"] > 10_000 and figures["dropped_bytes"] == 0
    scans = _scans(run)
    assert len(scans) >= 20
    near = [(s["d"][0], s["truth"][0]) for s in scans
            if s["truth"][0] is not None and s["truth"][0] < 2.6]
    # In real time the reader answers while the chair moves; the reading is still the
    # cast at the trigger, so within the board's +-1 cm.
    assert near and all(d is not None and abs(d - truth) <= 0.015 for d, truth in near)


@pytest.mark.parametrize("ultrasonic", ["emulated", "simavr"])
def test_unplugged_board_hangs_the_port_up_and_the_controller_reopens_it(
        tmp_path: Path, ultrasonic: str) -> None:
    """sonar_unplug in real time: the DUT's port (a link to the pty) hangs up and goes away
    for the fault's 3 s, then a new pty is behind the same path; the reference controller
    (firmware_stub/src/runtime.c) sees the hang-up, stops safely and reopens its port."""
    from hilbench.scenario import BUILTIN_DIR

    out = tmp_path / "u"
    proc = hilbench("run", str(BUILTIN_DIR / "faults" / "sonar_unplug.toml"), "--out", str(out),
                    "--ultrasonic", ultrasonic, "--repeat-degraded", "0", timeout=300)
    assert proc.returncode in (0, 1), proc.stderr
    (run,) = json.loads((out / "results.json").read_text())["runs"]
    run_dir = Path(run["run_dir"])
    assert "ultrasonic.tty" in (run_dir / "dut.cmd").read_text()
    stderr = (run_dir / "dut.stderr").read_text()
    assert "hang-up" in stderr and "reopened" in stderr, stderr
    assert "serial_reopens=1" in stderr
    verdicts = {v["name"]: v for v in run["verdicts"]}
    fault = verdicts["fault0:sonar_unplug:board"]
    assert fault["passed"] and fault["data"]["resumed"], fault
    assert not (run_dir / "ultrasonic.tty").exists()  # the bench took its port away again
