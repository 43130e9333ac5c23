"""The CAN contract (docs/contracts/can.md) through hilbench.protocol.can_codec."""

from __future__ import annotations

import random
import zlib

import pytest

from hilbench.protocol.can_codec import (
    CounterCheck,
    CounterSender,
    FrameValidator,
    WheelchairCan,
    crc8_sae_j1850,
)


@pytest.fixture(scope="module")
def can() -> WheelchairCan:
    return WheelchairCan()


def _crc8_bitwise(data: bytes) -> int:
    """Independent, table-free CRC-8/SAE-J1850 to cross-check the table version."""
    crc = 0xFF
    for byte in data:
        for bit in range(7, -1, -1):
            top = ((crc >> 7) ^ (byte >> bit)) & 1
            crc = (crc << 1) & 0xFF
            if top:
                crc ^= 0x1D
    return crc ^ 0xFF


# Check value from the CRC catalogue, and the AUTOSAR CRC library's SAE-J1850 examples.
CRC_VECTORS = [
    (b"123456789", 0x4B),
    (bytes.fromhex("00000000"), 0x59),
    (bytes.fromhex("F20183"), 0x37),
    (bytes.fromhex("0FAA0055"), 0x79),
    (bytes.fromhex("00FF5511"), 0xB8),
    (bytes.fromhex("332255AABBCCDDEEFF"), 0xCB),
    (bytes.fromhex("926B55"), 0x8C),
    (bytes.fromhex("FFFFFFFF"), 0x74),
    (b"", 0x00),
]


@pytest.mark.parametrize(("data", "expected"), CRC_VECTORS)
def test_crc8_known_vectors(data: bytes, expected: int) -> None:
    assert crc8_sae_j1850(data) == expected
    assert _crc8_bitwise(data) == expected


def test_crc8_matches_bitwise_reference_on_random_data() -> None:
    rng = random.Random(4)
    for _ in range(500):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 16)))
        assert crc8_sae_j1850(data) == _crc8_bitwise(data)


def test_message_ids_match_design(can: WheelchairCan) -> None:
    assert can.frame_id("JOYSTICK_DEMAND") == 0x101
    assert can.frame_id("ODOMETRY") == 0x111
    assert can.frame_id("MOTOR_COMMAND") == 0x201
    assert can.frame_id("CONTROLLER_STATUS") == 0x301
    assert can.name_of(0x201) == "MOTOR_COMMAND"
    assert can.name_of(0x7FF) is None


def _signal_edges(can: WheelchairCan, name: str) -> dict[str, list[float]]:
    message = can.db.get_message_by_name(name)
    edges: dict[str, list[float]] = {}
    for signal in message.signals:
        if signal.name in ("counter", "crc"):
            continue
        lo, hi, step = float(signal.minimum), float(signal.maximum), float(signal.scale)
        edges[signal.name] = sorted({lo, hi, lo + step, hi - step, min(max(0.0, lo), hi)})
    return edges


def _random_value(rng: random.Random, can: WheelchairCan, name: str, signal_name: str) -> float:
    signal = can.db.get_message_by_name(name).get_signal_by_name(signal_name)
    lo, hi = float(signal.minimum), float(signal.maximum)
    return rng.uniform(lo, hi)


@pytest.mark.parametrize(
    "name", ["JOYSTICK_DEMAND", "ODOMETRY", "MOTOR_COMMAND", "CONTROLLER_STATUS"]
)
def test_round_trip_over_full_ranges(can: WheelchairCan, name: str) -> None:
    rng = random.Random(zlib.crc32(name.encode()))
    edges = _signal_edges(can, name)
    message = can.db.get_message_by_name(name)
    cases: list[dict[str, float]] = []
    # Every edge of every signal, with the other signals at random points.
    for edge_signal, values in edges.items():
        for value in values:
            case = {s: _random_value(rng, can, name, s) for s in edges}
            case[edge_signal] = value
            cases.append(case)
    cases += [{s: _random_value(rng, can, name, s) for s in edges} for _ in range(2000)]
    for k, case in enumerate(cases):
        counter = k % 256
        frame_id, data = can.encode(name, case, counter)
        assert frame_id == message.frame_id
        assert len(data) == 8
        decoded = can.decode(frame_id, data)
        assert decoded is not None
        assert decoded.name == name
        assert decoded.crc_ok
        assert decoded.counter == counter
        assert data[6] == counter
        assert data[7] == crc8_sae_j1850(data[:7])
        assert set(decoded.signals) == set(case)
        for signal_name, value in case.items():
            step = float(message.get_signal_by_name(signal_name).scale)
            assert decoded.signals[signal_name] == pytest.approx(value, abs=step / 2 + 1e-9), (
                name,
                signal_name,
                value,
            )


def test_joystick_layout_matches_design_bytes(can: WheelchairCan) -> None:
    # Hand-computed from the contract (docs/contracts/can.md), independent of the DBC:
    # int16 LE x0.001, reserved 0.
    _, data = can.encode("JOYSTICK_DEMAND", {"v_d": 1.0, "w_d": -0.001}, 0x2A)
    body = bytes([0xE8, 0x03, 0xFF, 0xFF, 0x00, 0x00, 0x2A])
    assert data == body + bytes([crc8_sae_j1850(body)])


def test_odometry_layout_matches_design_bytes(can: WheelchairCan) -> None:
    _, data = can.encode("ODOMETRY", {"v": -0.54, "w": 0.3}, 255)
    v_raw, w_raw = (-540) & 0xFFFF, 300
    body = bytes([v_raw & 0xFF, v_raw >> 8, w_raw & 0xFF, w_raw >> 8, 0, 0, 255])
    assert data == body + bytes([crc8_sae_j1850(body)])


@pytest.mark.parametrize(
    ("flag", "bit"), [("longitudinal_assist", 0), ("lateral_assist", 1), ("safe_stop", 2)]
)
def test_motor_command_flag_bits(can: WheelchairCan, flag: str, bit: int) -> None:
    signals = {"v_cmd": 0.0, "w_cmd": 0.0, "longitudinal_assist": 0, "lateral_assist": 0,
               "safe_stop": 0}
    signals[flag] = 1
    _, data = can.encode("MOTOR_COMMAND", signals, 1)
    assert data[4] == 1 << bit
    assert data[5] == 0


def test_controller_status_layout(can: WheelchairCan) -> None:
    signals = {
        "state": 2,
        "fault_sensor_stale": 1,
        "fault_joystick_stale": 0,
        "fault_odometry_stale": 1,
        "fault_sensor_board_lost": 0,
        "fault_crc_counter_errors": 1,
        "nearest_d": 0xFFFF,
        "nearest_theta": 90.0,
    }
    _, data = can.encode("CONTROLLER_STATUS", signals, 9)
    assert data[0] == 2
    assert data[1] == 0b10101
    assert data[2:4] == b"\xff\xff"
    assert int.from_bytes(data[4:6], "little", signed=True) == 9000


def test_values_are_clipped_not_wrapped(can: WheelchairCan) -> None:
    _, data = can.encode("JOYSTICK_DEMAND", {"v_d": 40.0, "w_d": -1e9}, 0)
    decoded = can.decode(0x101, data)
    assert decoded is not None
    assert decoded.signals["v_d"] == pytest.approx(32.767)
    assert decoded.signals["w_d"] == pytest.approx(-32.768)
    _, data = can.encode(
        "CONTROLLER_STATUS",
        {"state": 9, "fault_sensor_stale": 3, "fault_joystick_stale": -1,
         "fault_odometry_stale": 0, "fault_sensor_board_lost": 0,
         "fault_crc_counter_errors": 0, "nearest_d": -5, "nearest_theta": float("inf")},
        0,
    )
    decoded = can.decode(0x301, data)
    assert decoded is not None
    assert decoded.signals["state"] == 3  # DBC range 0..3 is narrower than the 8-bit field
    assert decoded.signals["fault_sensor_stale"] == 1
    assert decoded.signals["fault_joystick_stale"] == 0
    assert decoded.signals["nearest_d"] == 0
    assert decoded.signals["nearest_theta"] == pytest.approx(327.67)


def test_values_are_rounded_to_resolution(can: WheelchairCan) -> None:
    _, data = can.encode("JOYSTICK_DEMAND", {"v_d": 0.0014, "w_d": -0.0016}, 0)
    assert int.from_bytes(data[0:2], "little", signed=True) == 1
    assert int.from_bytes(data[2:4], "little", signed=True) == -2


def test_missing_signal_is_named(can: WheelchairCan) -> None:
    with pytest.raises(ValueError, match="w_d"):
        can.encode("JOYSTICK_DEMAND", {"v_d": 0.1}, 0)


def test_unknown_signal_and_message_are_named(can: WheelchairCan) -> None:
    with pytest.raises(ValueError, match="speed"):
        can.encode("JOYSTICK_DEMAND", {"v_d": 0.1, "w_d": 0.0, "speed": 1.0}, 0)
    with pytest.raises(ValueError, match="BRAKE"):
        can.encode("BRAKE", {}, 0)
    with pytest.raises(ValueError, match="counter"):
        can.encode("JOYSTICK_DEMAND", {"v_d": 0.1, "w_d": 0.0}, 256)
    with pytest.raises(ValueError, match="v_d"):
        can.encode("JOYSTICK_DEMAND", {"v_d": float("nan"), "w_d": 0.0}, 0)


def test_decode_rejects_unknown_id_and_wrong_length(can: WheelchairCan) -> None:
    _, data = can.encode("JOYSTICK_DEMAND", {"v_d": 0.1, "w_d": 0.0}, 0)
    assert can.decode(0x100, data) is None
    assert can.decode(0x101, data[:7]) is None
    assert can.decode(0x101, data + b"\x00") is None


def test_every_single_bit_flip_is_a_bad_crc(can: WheelchairCan) -> None:
    _, data = can.encode("MOTOR_COMMAND", {"v_cmd": 0.3, "w_cmd": -0.2,
                                           "longitudinal_assist": 1, "lateral_assist": 0,
                                           "safe_stop": 0}, 77)
    for bit in range(64):
        corrupted = bytearray(data)
        corrupted[bit // 8] ^= 1 << (bit % 8)
        decoded = can.decode(0x201, bytes(corrupted))
        assert decoded is not None
        assert not decoded.crc_ok, bit


def test_counter_sender_wraps() -> None:
    sender = CounterSender(start=254)
    assert [sender.next() for _ in range(4)] == [254, 255, 0, 1]
    full = CounterSender()
    assert [full.next() for _ in range(257)] == [*range(256), 0]


def test_counter_check_repeats_and_jumps() -> None:
    check = CounterCheck()
    assert check.accept(254)
    assert check.accept(255)
    assert check.accept(0)  # the wrap is a normal step
    assert not check.accept(0)  # frozen sender
    assert check.repeats == 1
    assert check.jumps == 0
    assert check.accept(5)  # 4 frames lost: fresh, accepted, counted
    assert check.jumps == 1
    assert check.lost == 4
    assert check.accept(6)


def test_frame_validator_rejects_bad_crc_and_repeats(can: WheelchairCan) -> None:
    validator = FrameValidator()
    _, first = can.encode("JOYSTICK_DEMAND", {"v_d": 0.2, "w_d": 0.0}, 10)
    _, odo = can.encode("ODOMETRY", {"v": 0.2, "w": 0.0}, 10)
    frame = can.decode(0x101, first)
    assert frame is not None
    assert validator.accept(frame)
    assert not validator.accept(frame)  # same counter again
    other = can.decode(0x111, odo)
    assert other is not None
    assert validator.accept(other)  # counters are per id
    _, nxt = can.encode("JOYSTICK_DEMAND", {"v_d": 0.2, "w_d": 0.0}, 11)
    broken = bytearray(nxt)
    broken[0] ^= 0x40
    bad = can.decode(0x101, bytes(broken))
    assert bad is not None
    assert not validator.accept(bad)
    assert validator.crc_errors == 1
    good = can.decode(0x101, nxt)
    assert good is not None
    assert validator.accept(good)  # the bad frame did not consume counter 11
    assert validator.repeats == 1
