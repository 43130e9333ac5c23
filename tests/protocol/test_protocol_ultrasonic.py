"""The ultrasonic MAVLink profile (docs/contracts/ultrasonic-mavlink.md) through
hilbench.protocol.ultrasonic."""

from __future__ import annotations

import math
import os
import random
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from hilbench.protocol.ultrasonic import (
    NOTHING_IN_RANGE_CM,
    Heartbeat,
    Reading,
    UltrasonicDecoder,
    UltrasonicEncoder,
    bearing_to_quaternion,
    distance_to_cm,
    quaternion_to_bearing,
)
from hilbench.world.ring import SensorSpec, default_ring


def _angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2.0 * math.pi))


def _scan_values(k: int) -> list[float | None]:
    """A deterministic scan with in-range values, nothing-in-range and out-of-limit ones."""
    values: list[float | None] = [0.10 + 0.2 * i + 0.01 * k for i in range(12)]
    values[3] = None
    values[7] = 5.0  # beyond 2.8 m
    values[9] = 0.01  # below 4 cm: clipped
    return values


def _expected_cm(value: float | None) -> int:
    if value is None or value > 2.8:
        return NOTHING_IN_RANGE_CM
    return min(max(round(value * 100), 4), 280)


def _stream(scans: int = 3) -> bytes:
    encoder = UltrasonicEncoder()
    out = bytearray(encoder.heartbeat())
    for k in range(scans):
        out += encoder.scan(1000 + 50 * k, _scan_values(k))
    return bytes(out)


def _check_mavutil_messages(messages: list, scans: int) -> None:
    ring = default_ring()
    heartbeats = [m for m in messages if m.get_type() == "HEARTBEAT"]
    distances = [m for m in messages if m.get_type() == "DISTANCE_SENSOR"]
    assert len(heartbeats) == 1
    hb = heartbeats[0]
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID
    assert hb.get_srcComponent() == mavlink.MAV_COMP_ID_PERIPHERAL
    assert len(distances) == 12 * scans
    for n, m in enumerate(distances):
        k, i = divmod(n, 12)
        assert m.get_srcComponent() == 158
        assert m.id == i
        assert m.time_boot_ms == 1000 + 50 * k
        assert m.min_distance == 4
        assert m.max_distance == 280
        assert m.current_distance == _expected_cm(_scan_values(k)[i])
        assert m.type == mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND
        assert m.orientation == mavlink.MAV_SENSOR_ROTATION_CUSTOM
        assert m.covariance == 255
        assert m.signal_quality == 100
        assert m.horizontal_fov == pytest.approx(math.radians(45), abs=1e-6)
        # FRD yaw is clockwise: the quaternion's yaw is minus the ring's CCW bearing.
        w, x, y, z = m.quaternion
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        assert _angle_diff(-yaw, ring[i].bearing) < 1e-5
        assert _angle_diff(-yaw, math.radians(30 * i)) < 1e-5


def test_stream_parses_with_mavutil_from_file(tmp_path: Path, mavutil_v2) -> None:
    path = tmp_path / "ring.mavlink"  # not .bin: mavutil reads that as a DataFlash log
    data = _stream(scans=3)
    path.write_bytes(data)
    assert data[0] == 0xFD  # MAVLink v2 framing
    conn = mavutil_v2.mavlink_connection(str(path), notimestamps=True, dialect="common")
    messages = []
    while True:
        m = conn.recv_match(blocking=False)
        if m is None:
            break
        messages.append(m)
    conn.close()
    assert all(m.get_type() != "BAD_DATA" for m in messages)
    _check_mavutil_messages(messages, scans=3)


def test_stream_parses_with_mavutil_over_a_pty(mavutil_v2) -> None:
    master, slave = os.openpty()
    try:
        conn = mavutil_v2.mavlink_connection(os.ttyname(slave), baud=230400, dialect="common")
        os.write(master, _stream(scans=2))
        messages: list = []
        deadline = time.monotonic() + 10.0  # a liveness guard, not a timing assertion
        while len(messages) < 1 + 24 and time.monotonic() < deadline:
            m = conn.recv_match(blocking=True, timeout=0.5)
            if m is not None and m.get_type() != "BAD_DATA":
                messages.append(m)
        conn.close()
    finally:
        os.close(master)
        os.close(slave)
    _check_mavutil_messages(messages, scans=2)


def test_decoder_round_trip() -> None:
    decoder = UltrasonicDecoder()
    items = decoder.feed(_stream(scans=2), time=5.0)
    assert isinstance(items[0], Heartbeat)
    assert items[0] == Heartbeat(system_id=1, component_id=158, time=5.0)
    readings = [r for r in items if isinstance(r, Reading)]
    assert len(readings) == 24
    ring = default_ring()
    for n, r in enumerate(readings):
        k, i = divmod(n, 12)
        assert r.sensor_id == i
        assert _angle_diff(r.bearing, ring[i].bearing) < 1e-6
        assert -math.pi < r.bearing <= math.pi
        assert r.time_boot_ms == 1000 + 50 * k
        assert r.valid
        assert r.fov == pytest.approx(ring[i].fov, abs=1e-6)
        cm = _expected_cm(_scan_values(k)[i])
        if cm == NOTHING_IN_RANGE_CM:
            assert r.distance_m is None
        else:
            assert r.distance_m == pytest.approx(cm / 100)
    assert decoder.bad_frames == 0
    assert decoder.skipped_bytes == 0


def test_decoder_in_one_byte_chunks() -> None:
    decoder = UltrasonicDecoder()
    items = []
    for b in _stream(scans=1):
        items += decoder.feed(bytes([b]))
    assert len(items) == 13
    assert [r.sensor_id for r in items if isinstance(r, Reading)] == list(range(12))


def test_garbage_interleaved_is_skipped() -> None:
    rng = random.Random(42)
    encoder = UltrasonicEncoder()
    frames = [encoder.heartbeat()]
    for k in range(20):
        scan = encoder.scan(50 * k, _scan_values(k))
        # split the scan into its frames so garbage can go between them
        decoder = UltrasonicDecoder()
        assert len(decoder.feed(scan)) == 12
        frames.append(scan)
    stream = bytearray()
    for chunk in frames:
        # Garbage rich in magic bytes (0xFD, 0xFE) with plausible lengths is the hard case.
        noise = bytes(rng.choice([0xFD, 0xFE, 0x55, rng.randrange(256)]) for _ in range(40))
        stream += noise + chunk
    decoder, items = _feed_in_chunks(stream, rng, 200)
    readings = [r for r in items if isinstance(r, Reading)]
    assert sum(isinstance(r, Heartbeat) for r in items) == 1
    assert len(readings) == 12 * 20
    assert [r.sensor_id for r in readings] == list(range(12)) * 20
    assert decoder.bad_frames > 0
    assert decoder.skipped_bytes >= 40 * len(frames) - 40  # the tail may still be buffered


def test_corrupted_frame_is_dropped_and_counted() -> None:
    encoder = UltrasonicEncoder()
    scan = bytearray(encoder.scan(0, [1.0] * 12))
    frame_len = len(scan) // 12
    assert len(scan) == 12 * frame_len  # fixed-length frames for these values
    scan[frame_len * 4 + 15] ^= 0x01  # inside sensor 4's payload
    decoder = UltrasonicDecoder()
    items = decoder.feed(bytes(scan))
    assert [r.sensor_id for r in items if isinstance(r, Reading)] == [
        0, 1, 2, 3, 5, 6, 7, 8, 9, 10, 11
    ]
    assert decoder.bad_frames >= 1


def test_truncated_frame_waits_then_resynchronises() -> None:
    encoder = UltrasonicEncoder()
    first = encoder.scan(0, [1.0] * 12)
    second = encoder.scan(50, [2.0] * 12)
    decoder = UltrasonicDecoder()
    # The first scan is cut mid-frame; the second starts right after.
    cut = first[: len(first) - 10]
    items = decoder.feed(cut) + decoder.feed(second)
    readings = [r for r in items if isinstance(r, Reading)]
    assert [r.sensor_id for r in readings] == list(range(11)) + list(range(12))
    assert all(r.distance_m == pytest.approx(2.0) for r in readings[11:])


def test_invalid_quality_marks_reading_invalid() -> None:
    encoder = UltrasonicEncoder()
    quality = [100] * 12
    quality[5] = 1
    items = UltrasonicDecoder().feed(encoder.scan(0, [1.0] * 12, quality=quality))
    assert [r.valid for r in items] == [i != 5 for i in range(12)]


def test_custom_ring_and_ids() -> None:
    ring = [SensorSpec(index=7, bearing=-2.5, x=0.0, y=0.0, fov=0.3),
            SensorSpec(index=2, bearing=math.pi, x=0.0, y=0.0, fov=0.5)]
    encoder = UltrasonicEncoder(ring, system_id=42, component_id=99)
    items = UltrasonicDecoder().feed(encoder.heartbeat() + encoder.scan(7, [0.5, None]))
    assert items[0] == Heartbeat(system_id=42, component_id=99, time=None)
    a, b = items[1], items[2]
    assert isinstance(a, Reading)
    assert isinstance(b, Reading)
    assert (a.sensor_id, b.sensor_id) == (7, 2)
    assert _angle_diff(a.bearing, -2.5) < 1e-6
    assert _angle_diff(b.bearing, math.pi) < 1e-6
    assert a.fov == pytest.approx(0.3)
    assert a.distance_m == pytest.approx(0.5)
    assert b.distance_m is None


def test_standard_yaw_orientation_is_understood() -> None:
    # A third-party board may use MAV_SENSOR_ROTATION_YAW_90 (facing right in FRD).
    mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=158)
    msg = mav.distance_sensor_encode(0, 4, 280, 120, 1, 0, mavlink.MAV_SENSOR_ROTATION_YAW_90,
                                     255, 0.7, 0.7, (0, 0, 0, 0), 100)
    items = UltrasonicDecoder().feed(msg.pack(mav))
    assert len(items) == 1
    assert _angle_diff(items[0].bearing, -math.pi / 2) < 1e-9  # right is -90 deg CCW


def test_scan_input_errors_name_the_field() -> None:
    encoder = UltrasonicEncoder()
    with pytest.raises(ValueError, match="distances_m"):
        encoder.scan(0, [1.0] * 11)
    with pytest.raises(ValueError, match="quality"):
        encoder.scan(0, [1.0] * 12, quality=[100] * 3)
    with pytest.raises(ValueError, match=r"quality\[2\]"):
        encoder.scan(0, [1.0] * 12, quality=[100, 100, 300] + [100] * 9)


def test_distance_to_cm_limits() -> None:
    assert distance_to_cm(None) == 281
    assert distance_to_cm(float("nan")) == 281
    assert distance_to_cm(2.8) == 280
    assert distance_to_cm(2.8001) == 281
    assert distance_to_cm(0.0) == 4
    assert distance_to_cm(1.234) == 123


def test_quaternion_bearing_round_trip() -> None:
    for deg in range(-179, 181, 7):
        bearing = math.radians(deg)
        assert _angle_diff(quaternion_to_bearing(bearing_to_quaternion(bearing)), bearing) < 1e-12
    assert quaternion_to_bearing((0, 0, 0, 0)) is None


def test_board_lost_after_three_seconds_without_heartbeat() -> None:
    encoder = UltrasonicEncoder()
    decoder = UltrasonicDecoder()
    assert decoder.board_lost(now=0.0)
    decoder.feed(encoder.heartbeat(), time=10.0)
    assert not decoder.board_lost(now=12.9)
    decoder.feed(encoder.scan(0, [1.0] * 12), time=13.5)  # scans are not heartbeats
    assert decoder.board_lost(now=13.5)


def test_decoder_survives_random_mutations() -> None:
    """Flipped, dropped and inserted bytes never raise and never invent readings."""
    rng = random.Random(7)
    encoder = UltrasonicEncoder()
    clean = encoder.heartbeat() + b"".join(encoder.scan(50 * k, _scan_values(k))
                                           for k in range(4))
    for _ in range(300):
        data = bytearray(clean)
        for _ in range(rng.randrange(1, 12)):
            op = rng.randrange(3)
            at = rng.randrange(len(data))
            if op == 0:
                data[at] ^= 1 << rng.randrange(8)
            elif op == 1:
                del data[at]
            else:
                data.insert(at, rng.randrange(256))
        _decoder, items = _feed_in_chunks(data, rng, 64)
        readings = [r for r in items if isinstance(r, Reading)]
        # CRC-16 with CRC_EXTRA lets through a corrupted frame about once in 65536.
        assert len(readings) <= 48
        for r in readings:
            assert 0 <= r.sensor_id < 12
            assert r.distance_m is None or 0.04 <= r.distance_m <= 2.8


def test_decoder_on_pure_noise() -> None:
    rng = random.Random(11)
    decoder = UltrasonicDecoder()
    noise = bytes(rng.randrange(256) for _ in range(20000))
    items = decoder.feed(noise)
    assert items == []
    assert decoder.frames == 0
    # Everything but a possibly incomplete candidate at the end has been consumed.
    assert decoder.skipped_bytes > len(noise) - 300


def test_monitor_prints_scans_and_board_lost() -> None:
    import io

    from hilbench.protocol.ultrasonic_monitor import monitor

    encoder = UltrasonicEncoder()
    chunks = [
        (encoder.heartbeat(), 0.0),
        (encoder.scan(0, [1.0] * 11 + [None]), 0.05),
        (encoder.scan(50, [0.5] * 12, quality=[1] + [100] * 11), 0.10),
        (b"", 3.5),  # silence: no heartbeat for more than 3 s
        (encoder.heartbeat(), 3.6),
    ]
    out = io.StringIO()
    decoder = monitor(chunks, out)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("t=0 ms  0@+0=1.00 1@+30=1.00")
    assert lines[0].endswith("11@-30=-")
    assert lines[1] == "board lost: no heartbeat for 3 s"
    assert lines[2] == "board back: heartbeat from 1/158"
    assert lines[3].startswith("t=50 ms  0@+0=invalid 1@+30=0.50")
    assert lines[4] == "frames 26, bad frames 0, skipped bytes 0"
    assert decoder.frames == 26


def _feed_in_chunks(data: bytes | bytearray, rng: random.Random,
                    longest: int) -> tuple[UltrasonicDecoder, list]:
    """A fresh decoder fed `data` in random chunks of 1..longest-1 bytes, and what it gave."""
    decoder = UltrasonicDecoder()
    items: list = []
    pos = 0
    while pos < len(data):
        step = rng.randrange(1, longest)
        items += decoder.feed(bytes(data[pos : pos + step]))
        pos += step
    return decoder, items
