"""The CAN codec's shift-and-mask tables against cantools' own encode and decode.

WheelchairCan packs and unpacks frames from a layout it works out from the DBC at start-up;
these tests hold it to cantools (the DBC's library) on many random values of every message,
so the tables cannot drift from the contract.
"""

from __future__ import annotations

import dataclasses
import math
import random
import zlib

import pytest

from hilbench.protocol.can_codec import WheelchairCan, _raw_limits, _scaled_to_raw, crc8_sae_j1850

NAMES = ["JOYSTICK_DEMAND", "ODOMETRY", "MOTOR_COMMAND", "CONTROLLER_STATUS"]


@pytest.fixture(scope="module")
def can() -> WheelchairCan:
    return WheelchairCan()


def _cantools_frame(can: WheelchairCan, name: str, values: dict[str, float],
                    counter: int) -> bytes:
    """The frame as cantools packs it: raw values (rounded, clipped), counter, then the CRC."""
    message = can.db.get_message_by_name(name)
    raw: dict[str, int] = {}
    for s in message.signals:
        if s.name in values:
            lo, hi = _raw_limits(s)
            raw[s.name] = _scaled_to_raw(float(values[s.name]), float(s.scale),
                                         float(s.offset), lo, hi, s.name)
    raw["counter"] = counter
    raw["crc"] = 0
    body = message.encode(raw, scaling=False, strict=True)
    raw["crc"] = crc8_sae_j1850(body[:7])
    return message.encode(raw, scaling=False, strict=True)


def _random_physical(rng: random.Random, can: WheelchairCan, name: str) -> dict[str, float]:
    message = can.db.get_message_by_name(name)
    out: dict[str, float] = {}
    for s in message.signals:
        if s.name in ("counter", "crc"):
            continue
        lo, hi = float(s.minimum), float(s.maximum)
        pick = rng.random()
        if pick < 0.05:
            out[s.name] = rng.choice([math.inf, -math.inf, lo, hi, 0.0, -0.0])
        elif pick < 0.15:  # beyond the range: clipped, never wrapped
            out[s.name] = rng.uniform(lo - 3 * (hi - lo), hi + 3 * (hi - lo))
        elif pick < 0.25:  # exactly between two steps: the rounding rule shows
            out[s.name] = (rng.randint(int(lo / s.scale), int(hi / s.scale)) + 0.5) * s.scale
        else:
            out[s.name] = rng.uniform(lo, hi)
    return out


@pytest.mark.parametrize("name", NAMES)
def test_encode_is_cantools_byte_for_byte(can: WheelchairCan, name: str) -> None:
    rng = random.Random(zlib.crc32(name.encode()))
    pack = can.packer(name)
    order = can.payload_signals(name)
    for k in range(10000):
        values = _random_physical(rng, can, name)
        counter = k % 256
        expected = _cantools_frame(can, name, values, counter)
        frame_id, data = can.encode(name, values, counter)
        assert frame_id == can.frame_id(name)
        assert data == expected, (values, counter)
        assert pack([values[s] for s in order], counter) == expected


@pytest.mark.parametrize("name", NAMES)
def test_decode_is_cantools_on_random_frames(can: WheelchairCan, name: str) -> None:
    rng = random.Random(zlib.crc32(name.encode()) + 1)
    message = can.db.get_message_by_name(name)
    for k in range(10000):
        # Any 8 bytes: raw values outside the DBC ranges, set reserved bits, bad CRCs too.
        data = rng.randbytes(8)
        if k % 2:  # half of them with a good CRC
            data = data[:7] + bytes([crc8_sae_j1850(data[:7])])
        decoded = can.decode(message.frame_id, data)
        assert decoded is not None
        ref = message.decode(data, decode_choices=False, scaling=True)
        assert decoded.counter == ref.pop("counter")
        crc = ref.pop("crc")
        assert decoded.crc_ok == (crc == crc8_sae_j1850(data[:7]))
        assert decoded.crc_ok == bool(k % 2) or data[7] == crc8_sae_j1850(data[:7])
        # Same values, same key order (the recording writes the dict as it comes).
        assert list(decoded.signals.items()) == [(n, float(v)) for n, v in ref.items()]
        assert all(type(v) is float for v in decoded.signals.values())


def test_every_raw_value_of_every_16_bit_signal_decodes_as_cantools(can: WheelchairCan) -> None:
    for message in can.db.messages:
        for s in message.signals:
            if s.length != 16:
                continue
            for raw in range(1 << 16):
                data = (raw << s.start).to_bytes(8, "little")
                ref = message.decode(data, decode_choices=False, scaling=True)[s.name]
                decoded = can.decode(message.frame_id, data)
                assert decoded is not None
                assert decoded.signals[s.name] == float(ref), (message.name, s.name, raw)


@pytest.mark.parametrize("name", NAMES)
def test_the_cantools_path_gives_the_same_frames(can: WheelchairCan, name: str) -> None:
    # A message the tables cannot pack (a big-endian or float signal) goes through cantools;
    # forced here on the contract's own messages, it must agree with the tables.
    slow = WheelchairCan()
    for key, layout in slow._layouts.items():
        slow._layouts[key] = dataclasses.replace(layout, fast=False)
    slow._layout_by_id = {lay.message.frame_id: lay for lay in slow._layouts.values()}
    rng = random.Random(zlib.crc32(name.encode()) + 2)
    for k in range(2000):
        values = _random_physical(rng, can, name)
        assert slow.encode(name, values, k % 256) == can.encode(name, values, k % 256)
        data = rng.randbytes(8)
        assert slow.decode(can.frame_id(name), data) == can.decode(can.frame_id(name), data)


def test_packer_checks_its_input(can: WheelchairCan) -> None:
    pack = can.packer("JOYSTICK_DEMAND")
    with pytest.raises(ValueError, match="v_d, w_d"):
        pack([0.1], 0)
    with pytest.raises(ValueError, match="counter"):
        pack([0.1, 0.0], 256)
    with pytest.raises(ValueError, match="NaN"):
        pack([math.nan, 0.0], 0)
    with pytest.raises(ValueError, match="BRAKE"):
        can.packer("BRAKE")
