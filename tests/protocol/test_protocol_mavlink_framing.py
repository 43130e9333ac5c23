"""MavlinkFramer: byte-wise resynchronising MAVLink framing (hilbench.protocol.mavlink_framing)."""

from __future__ import annotations

import random

from pymavlink.dialects.v20 import common as mavlink

from hilbench.protocol.mavlink_framing import MavlinkFramer
from hilbench.protocol.ultrasonic import UltrasonicEncoder


def _frames() -> list[bytes]:
    encoder = UltrasonicEncoder()
    scan = encoder.scan(0, [1.0] * 12)
    size = len(scan) // 12
    return [encoder.heartbeat()] + [scan[k * size : (k + 1) * size] for k in range(12)]


def test_frames_come_back_byte_exact() -> None:
    frames = _frames()
    framer = MavlinkFramer()
    got = framer.feed(b"".join(frames))
    assert [raw for raw, _ in got] == frames
    assert [m.get_type() for _, m in got] == ["HEARTBEAT"] + ["DISTANCE_SENSOR"] * 12
    assert (framer.frames, framer.bad_frames, framer.skipped_bytes, framer.buffered) == (
        13, 0, 0, 0
    )


def test_stray_magic_with_a_short_length_does_not_swallow_the_next_frame() -> None:
    # 0xFD 0x01 claims a 13-byte frame; taking those 13 bytes would eat into the real one.
    frames = _frames()
    framer = MavlinkFramer()
    got = []
    for f in frames:
        got += framer.feed(b"\x00\x17garbage\xfd\x01" + f)
    assert [raw for raw, _ in got] == frames
    assert framer.bad_frames >= len(frames)
    assert framer.skipped_bytes == len(frames) * len(b"\x00\x17garbage\xfd\x01")


def test_mavlink_v1_frames_are_accepted() -> None:
    mav = mavlink.MAVLink(None, srcSystem=5, srcComponent=158)
    v1 = mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav, force_mavlink1=True)
    assert v1[0] == 0xFE
    (raw, msg), = MavlinkFramer().feed(b"\x55" + v1)
    assert raw == v1
    assert msg.get_srcSystem() == 5


def test_unknown_incompat_flags_and_ids_are_rejected() -> None:
    frame = bytearray(_frames()[0])
    frame[2] |= 0x02  # an incompatibility flag nobody defined
    framer = MavlinkFramer()
    assert framer.feed(bytes(frame)) == []
    assert framer.bad_frames == 1


def test_partial_frames_wait_for_the_rest() -> None:
    frames = _frames()
    stream = b"".join(frames)
    framer = MavlinkFramer()
    rng = random.Random(3)
    got = []
    pos = 0
    while pos < len(stream):
        step = rng.randrange(1, 40)
        got += framer.feed(stream[pos : pos + step])
        pos += step
    assert [raw for raw, _ in got] == frames
    assert framer.buffered == 0
