"""The encoder's per-frame output and the .tlog fast path give the same bytes as the
slow, parsing path (they exist only to save time in lockstep runs)."""

from __future__ import annotations

import random
from pathlib import Path

from hilbench.protocol.ultrasonic import UltrasonicEncoder
from hilbench.recording.tlog import TlogWriter


def test_scan_frames_are_the_scan_split_per_sensor() -> None:
    enc_a, enc_b = UltrasonicEncoder(), UltrasonicEncoder()
    rng = random.Random(4)
    for k in range(50):
        d = [None if rng.random() < 0.3 else rng.uniform(0.0, 3.5) for _ in range(12)]
        frames = enc_a.scan_frames(50 * k, d)
        assert len(frames) == 12
        assert b"".join(frames) == enc_b.scan(50 * k, d)


def test_write_frames_logs_what_write_would(tmp_path: Path) -> None:
    enc = UltrasonicEncoder()
    fast, slow = tmp_path / "fast.tlog", tmp_path / "slow.tlog"
    with TlogWriter(fast) as a, TlogWriter(slow) as b:
        for k in range(40):
            frames = [enc.heartbeat()] if k % 20 == 0 else []
            frames += enc.scan_frames(50 * k, [1.0 + 0.01 * k] * 12)
            t = 0.05 * k
            assert a.write_frames(t, frames) == b.write(t, b"".join(frames)) == len(frames)
        # A torn write (half a frame) must fall back to parsing and still log it whole.
        tail = enc.scan_frames(2000, [2.0] * 12)
        blob = b"".join(tail)
        a.write(2.0, blob[:30])
        b.write(2.0, blob[:30])
        assert a.write_frames(2.0, [blob[30:]]) == b.write(2.0, blob[30:]) == 12
    assert fast.read_bytes() == slow.read_bytes()


def test_write_frames_on_odd_frames_matches_write(tmp_path: Path) -> None:
    # Frames the inline check refuses (short, a byte too many, noise, a frame cut short)
    # and none at all: the same record as the parsing path.
    enc = UltrasonicEncoder()
    good = enc.scan_frames(0, [1.0] * 12)
    cases = [[], good[:2], [good[2] + b"\x00"], good[3:5], [b"\x00junk"], good[5:7],
             [good[7], good[8][:-1]], good[9:], [good[0][:2]]]
    fast, slow = tmp_path / "fast.tlog", tmp_path / "slow.tlog"
    with TlogWriter(fast) as a, TlogWriter(slow) as b:
        for k, frames in enumerate(cases):
            t = 0.05 * k
            assert a.write_frames(t, frames) == b.write(t, b"".join(frames))
    assert fast.read_bytes() == slow.read_bytes()
