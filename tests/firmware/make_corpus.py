"""Regenerates the kept libFuzzer seed corpus in tests/firmware/corpus/.

The seeds are real traffic: MAVLink made by pymavlink, CAN frames with the
contract's CRC-8/SAE-J1850 and counters. Run from the repository root:
``python tests/firmware/make_corpus.py``; the output is deterministic.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

CORPUS = Path(__file__).resolve().parent / "corpus"
JOYSTICK_DEMAND = 0x101
ODOMETRY = 0x111


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF)."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def velocity_payload(v_raw: int, w_raw: int, counter: int) -> bytes:
    """An 8-byte JOYSTICK_DEMAND/ODOMETRY payload with its CRC."""
    body = struct.pack("<hhHB", v_raw, w_raw, 0, counter & 0xFF)
    return body + bytes([crc8_sae_j1850(body)])


def mavlink_scan(seq_start: int, near_cm: int, heartbeat: bool) -> bytes:
    """One ring scan (12 DISTANCE_SENSOR), optionally after a HEARTBEAT."""
    link = mavlink2.MAVLink(None, srcSystem=1, srcComponent=158)
    link.seq = seq_start
    out = b""
    if heartbeat:
        out += link.heartbeat_encode(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink2.MAV_STATE_ACTIVE,
        ).pack(link)
    for sensor in range(12):
        yaw = -math.radians(30 * sensor)
        quaternion = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        distance = near_cm if sensor == 0 else 281
        out += link.distance_sensor_encode(
            0, 4, 280, distance, mavlink2.MAV_DISTANCE_SENSOR_ULTRASOUND, sensor,
            mavlink2.MAV_SENSOR_ROTATION_CUSTOM, 255, math.radians(45), 0.0, quaternion,
            100,
        ).pack(link)
    return out


def can_record(can_id: int, payload: bytes, dt_ms: int) -> bytes:
    """One 12-byte record of fuzz_can's input format."""
    return bytes([can_id & 0xFF, (can_id >> 8) & 0x07, len(payload)]) + payload.ljust(8, b"\0") \
        + bytes([dt_ms])


def controller_ops(scan: bytes, steps: int) -> bytes:
    """fuzz_controller's input: serial chunks, CAN frames and clock steps."""
    ops = bytearray([0])
    for start in range(0, len(scan), 200):
        chunk = scan[start:start + 200]
        ops += bytes([100, len(chunk)]) + chunk
    for step in range(steps):
        ops += bytes([0]) + can_record(ODOMETRY, velocity_payload(300, 0, step), 0)[:11]
        ops += bytes([0]) + can_record(JOYSTICK_DEMAND, velocity_payload(400, 200, step), 0)[:11]
        ops += bytes([200, 5])
    return bytes(ops)


def main() -> None:
    """Writes every seed file."""
    seeds: dict[str, bytes] = {}
    scan = mavlink_scan(0, 120, heartbeat=True)
    seeds["mavlink/scan_with_heartbeat"] = b"\x10" + scan
    seeds["mavlink/scan_nothing_in_range"] = b"\x3f" + mavlink_scan(20, 281, heartbeat=False)
    seeds["mavlink/truncated_then_good"] = b"\x07" + scan[:25] + scan[40:]
    corrupted = bytearray(scan)
    corrupted[30] ^= 0x5A
    seeds["mavlink/corrupted"] = b"\x01" + bytes(corrupted)
    seeds["mavlink/garbage_prefix"] = b"\x20" + bytes(range(0, 256, 7)) + scan[:120]

    records = b""
    for step in range(12):
        records += can_record(ODOMETRY, velocity_payload(350, 0, step), 10)
        records += can_record(JOYSTICK_DEMAND, velocity_payload(400, -150, step), 10)
    seeds["can/driving_forward"] = b"\x50" + records
    bad = can_record(JOYSTICK_DEMAND, velocity_payload(400, 0, 3)[:7] + b"\x00", 5)
    repeat = can_record(JOYSTICK_DEMAND, velocity_payload(400, 0, 3), 5)
    short = can_record(JOYSTICK_DEMAND, velocity_payload(400, 0, 4)[:5], 5)
    seeds["can/rejects"] = b"\x30" + records[:48] + bad + repeat + repeat + short
    seeds["can/reverse_to_wall"] = b"\x20" + b"".join(
        can_record(ODOMETRY, velocity_payload(-200, 0, i), 10)
        + can_record(JOYSTICK_DEMAND, velocity_payload(-300, 100, i), 10)
        for i in range(8)
    )

    seeds["controller/drive_with_scan"] = controller_ops(scan, 10)
    seeds["controller/drive_then_silence"] = controller_ops(scan, 4) + bytes([200, 200] * 3)

    for name, content in seeds.items():
        path = CORPUS / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
    print(f"wrote {len(seeds)} seeds, {sum(map(len, seeds.values()))} bytes, under {CORPUS}")


if __name__ == "__main__":
    main()
