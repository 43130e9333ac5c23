"""The ultrasonic encoder's own DISTANCE_SENSOR packer against pymavlink's, byte for byte."""

from __future__ import annotations

import math
import random

import pytest

from hilbench.protocol.ultrasonic import UltrasonicDecoder, UltrasonicEncoder, distance_to_cm
from hilbench.world.ring import default_ring


def _random_scan(rng: random.Random, n: int) -> tuple[list[float | None], list[int] | None]:
    distances: list[float | None] = []
    for _ in range(n):
        pick = rng.random()
        if pick < 0.1:
            distances.append(None)
        elif pick < 0.15:
            distances.append(rng.choice([math.nan, math.inf, 0.0, 0.04, 2.8, 2.805, 1e9]))
        else:
            distances.append(rng.uniform(0.0, 3.2))
    quality = None
    if rng.random() < 0.7:
        # 0 makes the payload end in zero bytes, which MAVLink 2 strips.
        quality = [rng.choice([0, 0, 1, 50, 100]) for _ in range(n)]
    return distances, quality


@pytest.mark.parametrize(("count", "system_id", "component_id"),
                         [(12, 1, 158), (8, 7, 0), (1, 255, 255)])
def test_scan_frames_are_pymavlinks_bytes(count: int, system_id: int,
                                          component_id: int) -> None:
    rng = random.Random(count * 1000 + system_id)
    ring = default_ring(count=count)
    ours = UltrasonicEncoder(ring, system_id=system_id, component_id=component_id)
    ref = UltrasonicEncoder(ring, system_id=system_id, component_id=component_id)
    decoder = UltrasonicDecoder()
    for k in range(600):  # the sequence number wraps twice, heartbeats in between
        if k % 20 == 0:
            assert ours.heartbeat() == ref.heartbeat()
        boot = rng.choice([0, k * 50, 0xFFFFFFFF, rng.randrange(1 << 32)])
        distances, quality = _random_scan(rng, count)
        frames = ours.scan_frames(boot, distances, quality)
        qualities = [100] * count if quality is None else quality
        expected = ref._scan_frames_pymavlink(boot, [distance_to_cm(d) for d in distances],
                                              qualities)
        assert frames == expected, k
        assert len(decoder.feed(b"".join(frames))) == count
    assert decoder.bad_frames == 0
    assert ours._mav.seq == ref._mav.seq
    assert ours._mav.total_bytes_sent == ref._mav.total_bytes_sent


def test_a_bad_quality_sends_nothing() -> None:
    enc = UltrasonicEncoder(default_ring(count=3))
    with pytest.raises(ValueError, match=r"quality\[2\]"):
        enc.scan_frames(0, [1.0, 1.0, 1.0], [100, 100, 101])
    assert enc._mav.seq == 0
    assert len(enc.scan_frames(0, [1.0, 1.0, 1.0])) == 3
