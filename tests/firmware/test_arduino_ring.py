"""The ultrasonic ring sketch (firmware_stub/arduino): host C tests, its stream, its AVR build."""

from __future__ import annotations

import itertools
import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink
from support import REPO_ROOT

from hilbench.protocol.ultrasonic import (
    NOTHING_IN_RANGE_CM,
    Heartbeat,
    Reading,
    UltrasonicDecoder,
    UltrasonicEncoder,
)
from hilbench.world.ring import default_ring

ARDUINO = REPO_ROOT / "firmware_stub" / "arduino"
RING_SIM = ARDUINO / "build" / "host" / "ring_sim"

# Per-sensor targets for the simulated board, and what the stream must say about them.
# 272 cm is the farthest a 3-group schedule can time (docs/contracts/ultrasonic-mavlink.md).
TARGETS = ["40", "100", "none", "250", "272", "broken", "4", "1", "300", "150", "275", "60"]


def _expected(target: str) -> tuple[int, int]:
    """(current_distance cm, signal_quality) the board must report for a target."""
    if target == "broken":
        return NOTHING_IN_RANGE_CM, 1
    if target == "none" or int(target) > 272:
        return NOTHING_IN_RANGE_CM, 100
    return max(int(target), 4), 100


def _make(*targets: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["make", "-s", "-C", str(ARDUINO), *targets],
        capture_output=True,
        text=True,
        check=False,
    )


@pytest.fixture(scope="module")
def ring_sim() -> Path:
    result = _make("sim")
    assert result.returncode == 0, result.stdout + result.stderr
    return RING_SIM


@pytest.fixture(scope="module")
def sim_stream(ring_sim: Path, tmp_path_factory: pytest.TempPathFactory) -> bytes:
    out = tmp_path_factory.mktemp("ring") / "ring.mavlink"
    result = subprocess.run(
        [str(ring_sim), "--seconds", "1.2", "--targets", ",".join(TARGETS), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "0 scans superseded" in result.stderr
    return out.read_bytes()


def test_host_c_tests_pass() -> None:
    result = _make("test")
    assert result.returncode == 0, result.stdout + result.stderr
    # Once plain, once under AddressSanitizer + UBSan.
    assert len(re.findall(r"test_ring: all \d+ checks passed", result.stdout)) == 2, result.stdout


def test_sim_stream_parses_with_mavutil(
    sim_stream: bytes, tmp_path: Path, mavutil_v2
) -> None:
    path = tmp_path / "ring.mavlink"
    path.write_bytes(sim_stream)
    conn = mavutil_v2.mavlink_connection(str(path), notimestamps=True, dialect="common")
    messages = []
    while (m := conn.recv_match(blocking=False)) is not None:
        messages.append(m)
    conn.close()
    assert messages, "no MAVLink frames in the board's stream"
    assert all(m.get_type() != "BAD_DATA" for m in messages)
    assert messages[0].get_type() == "HEARTBEAT"
    hb = messages[0]
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID
    assert hb.get_srcComponent() == mavlink.MAV_COMP_ID_PERIPHERAL
    heartbeats = [m for m in messages if m.get_type() == "HEARTBEAT"]
    assert len(heartbeats) == 2  # at boot and at 1 s
    distances = [m for m in messages if m.get_type() == "DISTANCE_SENSOR"]
    assert len(distances) >= 23 * 12  # 24 scans in 1.2 s, the last may still be on the wire
    ring = default_ring()
    scan_times = sorted({m.time_boot_ms for m in distances})
    assert [b - a for a, b in itertools.pairwise(scan_times)] == [50] * (len(scan_times) - 1)
    for n, m in enumerate(distances):
        i = n % 12
        assert m.id == i
        assert m.get_srcComponent() == 158
        assert (m.current_distance, m.signal_quality) == _expected(TARGETS[i]), i
        assert (m.min_distance, m.max_distance, m.covariance) == (4, 280, 255)
        assert m.type == mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND
        assert m.orientation == mavlink.MAV_SENSOR_ROTATION_CUSTOM
        assert m.horizontal_fov == pytest.approx(ring[i].fov, abs=1e-6)
        w, x, y, z = m.quaternion
        yaw_frd = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        assert abs(math.remainder(-yaw_frd - ring[i].bearing, 2 * math.pi)) < 1e-5


def test_sim_stream_matches_the_python_encoder(sim_stream: bytes) -> None:
    """The board and the bench's emulator say the same thing about the same distances."""
    board = UltrasonicDecoder().feed(sim_stream)
    board_readings = [r for r in board if isinstance(r, Reading)][:12]
    assert isinstance(board[0], Heartbeat)
    distances = []
    quality = []
    for target in TARGETS:
        cm, q = _expected(target)
        distances.append(None if cm == NOTHING_IN_RANGE_CM else cm / 100)
        quality.append(q)
    encoder = UltrasonicEncoder()
    emulated = UltrasonicDecoder().feed(
        encoder.scan(board_readings[0].time_boot_ms, distances, quality=quality)
    )
    assert len(emulated) == len(board_readings) == 12
    for a, b in zip(board_readings, emulated, strict=True):
        assert (a.sensor_id, a.distance_m, a.valid, a.time_boot_ms, a.signal_quality) == (
            b.sensor_id,
            b.distance_m,
            b.valid,
            b.time_boot_ms,
            b.signal_quality,
        )
        assert abs(math.remainder(a.bearing - b.bearing, 2 * math.pi)) < 1e-5
        assert a.fov == pytest.approx(b.fov)


def test_sim_survives_clock_wrap(ring_sim: Path, tmp_path: Path) -> None:
    out = tmp_path / "wrap.mavlink"
    result = subprocess.run(
        [str(ring_sim), "--seconds", "1.0", "--start-us", str(2**32 - 300_000), "--out",
         str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "0 resyncs" in result.stderr
    readings = [r for r in UltrasonicDecoder().feed(out.read_bytes()) if isinstance(r, Reading)]
    times = sorted({r.time_boot_ms for r in readings})
    assert times == list(range(0, 50 * len(times), 50))


def test_sim_rejects_bad_arguments(ring_sim: Path) -> None:
    result = subprocess.run(
        [str(ring_sim), "--targets", "12,abc"], capture_output=True, text=True, check=False
    )
    assert result.returncode == 2
    assert "--targets" in result.stderr
    assert "abc" in result.stderr
    result = subprocess.run([str(ring_sim), "--bogus", "1"], capture_output=True, text=True,
                            check=False)
    assert result.returncode == 2
    assert "--bogus" in result.stderr


@pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="avr-gcc not installed")
def test_avr_build_fits_a_mega_2560() -> None:
    result = _make("avr")
    assert result.returncode == 0, result.stdout + result.stderr
    program = re.search(r"Program:\s+(\d+) bytes", result.stdout)
    data = re.search(r"Data:\s+(\d+) bytes", result.stdout)
    assert program and data, result.stdout
    print(f"ATmega2560 ultrasonic ring: flash {program.group(1)} B, RAM {data.group(1)} B")
    assert int(program.group(1)) < 256 * 1024
    assert int(data.group(1)) < 8 * 1024
    assert (ARDUINO / "build" / "avr" / "ultrasonic_ring.hex").is_file()


SIMAVR_READY = (
    shutil.which("avr-gcc") is not None and Path("/usr/include/simavr/sim_avr.h").is_file()
)


@pytest.mark.skipif(not SIMAVR_READY, reason="avr-gcc or libsimavr-dev not installed")
def test_avr_image_runs_on_simulated_atmega2560(tmp_path: Path, mavutil_v2) -> None:
    """The real ATmega2560 image (Timer1 clock, echo interrupts, UART ISR) on simavr, with
    emulated HC-SR04s on its pins: its serial output is the profile, with the right values."""
    result = _make("simavr")
    assert result.returncode == 0, result.stdout + result.stderr
    out = tmp_path / "avr.mavlink"
    triggers = tmp_path / "triggers.txt"
    run = subprocess.run(
        [str(ARDUINO / "build" / "simavr" / "ring_simavr"),
         str(ARDUINO / "build" / "avr" / "ultrasonic_ring.elf"), "--seconds", "1.6",
         "--targets", ",".join(TARGETS), "--out", str(out), "--triggers", str(triggers)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert "0 too-short trigger pulses" in run.stderr

    conn = mavutil_v2.mavlink_connection(str(out), notimestamps=True, dialect="common")
    messages = []
    while (m := conn.recv_match(blocking=False)) is not None:
        messages.append(m)
    conn.close()
    assert all(m.get_type() != "BAD_DATA" for m in messages)
    assert [m.get_type() for m in messages].count("HEARTBEAT") == 2
    distances = [m for m in messages if m.get_type() == "DISTANCE_SENSOR"]
    assert len(distances) >= 30 * 12  # 32 scans in 1.6 s; the last may still be on the wire
    by_scan: dict[int, list] = {}
    for m in distances:
        by_scan.setdefault(m.time_boot_ms, []).append(m)
    times = sorted(by_scan)
    # Every scan is complete (nothing superseded), and the scans are 50 ms apart.
    assert all([m.id for m in by_scan[t]] == list(range(12)) for t in times[:-1])
    assert [b - a for a, b in itertools.pairwise(times)] == [50] * (len(times) - 1)
    for m in distances:
        target = TARGETS[m.id]
        cm, quality = _expected(target)
        assert m.signal_quality == quality, (m.id, target)
        if target in ("none", "broken") or int(target) > 280:
            assert m.current_distance == NOTHING_IN_RANGE_CM, (m.id, target)
        elif int(target) >= 270:
            # Within a few cm of the window's reach: interrupt latency decides (profile doc).
            assert m.current_distance == NOTHING_IN_RANGE_CM or abs(
                m.current_distance - int(target)) <= 1, (m.id, target, m.current_distance)
        else:
            # Interrupt latency when echoes of a group end together: +-1 cm (58 us).
            assert abs(m.current_distance - cm) <= 1, (m.id, target, m.current_distance)

    # Sensors fired in the 3 groups of 4, a group every 16.67 ms of simulated time.
    events = sorted(
        tuple(int(v) for v in line.split()) for line in triggers.read_text().splitlines()
    )
    clusters: list[tuple[int, set[int]]] = []
    for t_us, sensor in events:
        if clusters and t_us - clusters[-1][0] < 100:  # one group's pins go within 100 us
            clusters[-1][1].add(sensor)
        else:
            clusters.append((t_us, {sensor}))
    assert {frozenset(c) for _, c in clusters} == {
        frozenset({0, 3, 6, 9}), frozenset({1, 4, 7, 10}), frozenset({2, 5, 8, 11})
    }
    assert [sorted(c)[0] % 3 for _, c in clusters] == [k % 3 for k in range(len(clusters))]
    gaps = [b[0] - a[0] for a, b in itertools.pairwise(clusters)]
    assert all(16_000 <= g <= 17_000 for g in gaps), gaps
