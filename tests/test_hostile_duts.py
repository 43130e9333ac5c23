"""Hostile controllers: each gets a verdict that names what it did, the bench is unharmed,
and nothing it started outlives the run (firmware_stub/test_duts/README.md).

Every run here is a real `hilbench run` of a 2 s scenario against a real hostile binary.
Each DUT's processes carry a tag in their environment, so a survivor is found by scanning
/proc whatever it renamed itself to, whichever session it moved to.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import pytest
from support import REPO_ROOT, hilbench

BUILD = REPO_ROOT / "firmware_stub" / "build"
TEST_DUTS = REPO_ROOT / "firmware_stub" / "test_duts"
ARGS = " --can {can} --ultrasonic {ultrasonic} --baud {baud}"
TAG = "HILBENCH_HOSTILE_TAG"
#: The tags of this module's runs so far (the last test checks none left anything).
TAGS_USED: list[str] = []

SCENARIO = """\
name = "{name}"
duration = {duration}
seed = 1
[driver]
model = "blind"
[expect]
collision = false
"""


def tagged_processes(tag: str) -> list[tuple[int, str]]:
    """Live processes whose environment carries `tag` (zombies have no environment)."""
    found = []
    needle = f"{TAG}={tag}".encode()
    for name in os.listdir("/proc"):
        if not name.isdigit() or int(name) == os.getpid():
            continue
        try:
            env = Path(f"/proc/{name}/environ").read_bytes()
            if needle in env.split(b"\0"):
                found.append((int(name), Path(f"/proc/{name}/comm").read_text().strip()))
        except OSError:
            continue
    return found


def run_hostile(tmp_path: Path, controller: str, *extra: str, duration: float = 2.0,
                clock: str = "realtime") -> tuple[dict, Path]:
    """One run against `controller`; returns its record and run folder. Asserts the bench
    ended with a verdict (exit 0/1, a valid results.json) and left nothing running."""
    scenario = tmp_path / "hostile.toml"
    scenario.write_text(SCENARIO.format(name="hostile", duration=duration))
    out = tmp_path / "out"
    tag = uuid.uuid4().hex
    TAGS_USED.append(tag)
    proc = hilbench("run", str(scenario), "--controller", controller, "--out", str(out),
                    "--clock", clock, "--repeat-degraded", "0", *extra, timeout=180,
                    env={**os.environ, TAG: tag})
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert tagged_processes(tag) == [], "processes outlived the run"
    (record,) = json.loads((out / "results.json").read_text())["runs"]
    assert record["containment"]["still_running"] == []
    assert record["containment"]["groups_removed"] is True
    return record, Path(record["run_dir"])


def failing(record: dict) -> dict[str, str]:
    return {v["name"]: v["detail"] for v in record["verdicts"] if not v["passed"]}


@pytest.fixture(scope="module")
def built(bench_built: Path) -> Path:
    return bench_built


def test_fork_bomb_is_refused_and_named(built, tmp_path) -> None:
    record, run_dir = run_hostile(tmp_path, str(BUILD / "hostile-forkbomb") + ARGS)
    detail = failing(record)["dut_limits"]
    assert "processes" in detail and "forks refused" in detail, detail
    assert record["containment"]["peaks"]["processes"] <= 256
    # The children (blocked in pause(), SIGTERM ends them) were left behind and ended.
    assert record["containment"]["left_behind_count"] >= 200
    assert "children started" in (run_dir / "dut.stderr").read_text()


def test_allocation_is_refused_under_an_address_space_limit(built, tmp_path) -> None:
    record, run_dir = run_hostile(tmp_path, str(BUILD / "hostile-alloc") + ARGS,
                                  "--dut-limit", "address_space_mb=256")
    assert "address_space_mb" in failing(record)["dut_limits"]
    assert "then refused" in (run_dir / "dut.stderr").read_text()


def test_a_dut_over_its_memory_limit_is_killed_and_named(built, tmp_path) -> None:
    record, _ = run_hostile(tmp_path, str(BUILD / "hostile-alloc") + ARGS,
                            "--dut-limit", "memory_mb=128")
    bad = failing(record)
    assert "memory_mb" in bad["dut_limits"] and "killed" in bad["dut_limits"]
    assert "DUT_EXITED" in bad and "SIGKILL" in bad["DUT_EXITED"]


def test_a_descriptor_leak_is_named(built, tmp_path) -> None:
    record, run_dir = run_hostile(tmp_path, str(BUILD / "hostile-fd-leak") + ARGS,
                                  "--dut-limit", "open_files=64")
    assert "open_files" in failing(record)["dut_limits"]
    assert "Too many open files" in (run_dir / "dut.stderr").read_text()


def test_cpu_time_limit_stops_a_spinning_dut(built, tmp_path) -> None:
    record, run_dir = run_hostile(tmp_path, "sh -c 'while :; do :; done'",
                                  "--dut-limit", "cpu_s=1", duration=6.0)
    bad = failing(record)
    assert "cpu_s" in bad["dut_limits"], bad
    assert "SIGXCPU" in (run_dir / "dut.exit").read_text() or "SIGKILL" in bad["DUT_EXITED"]


def test_a_can_flood_is_named_and_the_bench_frames_still_flow(built, tmp_path) -> None:
    record, run_dir = run_hostile(tmp_path, str(BUILD / "hostile-can-flood") + ARGS)
    detail = failing(record)["can_babble"]
    assert "DUT_CAN_BABBLE" in detail and "0x000" in detail
    monitor = record["timing"]["nodes"]["can_monitor"]
    assert monitor["frames_not_recorded"] > 0
    # The flooding DUT itself counted the bench's frames it heard meanwhile: 50 a second
    # each for the 2 s run.
    heard = (run_dir / "dut.stderr").read_text().split("heard ")[1].split()
    joystick, odometry = int(heard[1]), int(heard[3])
    assert joystick >= 80 and odometry >= 80, heard


def test_every_id_and_length_is_taken_without_harm(built, tmp_path) -> None:
    record, run_dir = run_hostile(tmp_path, str(BUILD / "hostile-every-frame") + ARGS)
    stderr = (run_dir / "dut.stderr").read_text()
    assert "frames sent (128 FD)" in stderr, stderr
    assert "can_babble" in failing(record)
    # After its sweep the DUT runs as the reference and the bench still hears it.
    assert record["metrics"], record


@pytest.mark.parametrize("name", ["serial-garbage", "pty-settings"])
def test_a_hostile_serial_port_user_gets_a_verdict(built, tmp_path, name) -> None:
    record, _ = run_hostile(tmp_path, str(BUILD / f"hostile-{name}") + ARGS)
    # The DUT never drives the chair; the bench ran to the end regardless.
    assert "dut_alive" in failing(record)
    assert record["sim_s"] >= 1.99


def test_closed_stdout_and_stderr_do_not_matter(built, tmp_path) -> None:
    record, _ = run_hostile(tmp_path, str(TEST_DUTS / "close_stdio.sh") + ARGS)
    assert set(failing(record)) <= {"timing"}, failing(record)


def test_ignored_signals_and_an_escaped_session_are_killed(built, tmp_path) -> None:
    record, _ = run_hostile(tmp_path, str(BUILD / "hostile-ignore-signals") + ARGS)
    c = record["containment"]
    assert c["killed_count"] >= 3, c  # the main process, the setsid child, the orphan
    assert "DUT_UNCONTAINED" in failing(record)["dut_shutdown"]


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_the_sigterm_ignoring_wrapper_leaves_nothing(built, tmp_path, clock) -> None:
    record, _ = run_hostile(tmp_path, str(TEST_DUTS / "ignore_term.sh"), clock=clock)
    c = record["containment"]
    assert {k["cmd"] for k in c["killed"]} == {"sleep 777", "sleep 778"}
    assert "DUT_UNCONTAINED" in failing(record)["dut_shutdown"]
    if clock == "lockstep":
        assert "LOCKSTEP_ESCAPE" in failing(record)["lockstep"]


def test_the_next_run_is_unharmed(built, tmp_path) -> None:
    """After the hostile runs nothing of theirs is left, and the reference passes: a safety
    scenario in lockstep (exactly), and a short real-time run (where a loaded machine may
    still fall behind the wall clock: TIMING_DEGRADED is load, not a hostile leftover)."""
    assert [p for tag in TAGS_USED for p in tagged_processes(tag)] == []
    scenario = tmp_path / "next.toml"
    scenario.write_text(SCENARIO.format(name="hostile", duration=3.0))
    for clock, path in (("lockstep", "safety/ahead.toml"), ("realtime", str(scenario))):
        out = tmp_path / clock
        proc = hilbench("run", path, "--clock", clock, "--out", str(out),
                        "--repeat-degraded", "2", timeout=300)
        assert proc.returncode in (0, 1), proc.stderr
        (record,) = json.loads((out / "results.json").read_text())["runs"]
        assert set(failing(record)) <= ({"timing"} if clock == "realtime" else set()), (
            failing(record))
        assert record["containment"]["killed_count"] == 0
        assert record["containment"]["left_behind_count"] == 0
