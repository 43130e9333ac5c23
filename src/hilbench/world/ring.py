"""The ultrasonic sensor ring's geometry.

See docs/contracts/ultrasonic-mavlink.md#default-ring and docs/design.md#physics-and-geometry.

Body frame: x forward, y left, origin at the chair's centre (a mid-wheel-drive
chair turns about it). Bearings are counter-clockwise from forward, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Chair outline defaults (docs/design.md#physics-and-geometry): a 1.10 m x 0.66 m rectangle.
CHAIR_LENGTH_M = 1.10
CHAIR_WIDTH_M = 0.66
#: The paper's sensors: 45 deg beams, 12 of them, 30 deg apart.
BEAM_WIDTH_RAD = math.radians(45.0)
SENSOR_COUNT = 12
MIN_RANGE_M = 0.04
MAX_RANGE_M = 2.8


@dataclass(frozen=True)
class SensorSpec:
    """One ultrasonic sensor: its index, mounting point and beam direction."""

    index: int
    bearing: float  # rad, counter-clockwise from forward
    x: float  # m, body frame
    y: float  # m, body frame
    fov: float = BEAM_WIDTH_RAD


def outline_point_at_bearing(bearing: float, length: float, width: float) -> tuple[float, float]:
    """Where a ray from the chair's centre at `bearing` leaves its rectangular outline."""
    c, s = math.cos(bearing), math.sin(bearing)
    half_l, half_w = length / 2.0, width / 2.0
    # Scale the unit ray until it meets the nearer of the two bounding edges it points at.
    scale_x = half_l / abs(c) if abs(c) > 1e-12 else math.inf
    scale_y = half_w / abs(s) if abs(s) > 1e-12 else math.inf
    r = min(scale_x, scale_y)
    return r * c, r * s


def default_ring(
    count: int = SENSOR_COUNT,
    length: float = CHAIR_LENGTH_M,
    width: float = CHAIR_WIDTH_M,
    fov: float = BEAM_WIDTH_RAD,
) -> list[SensorSpec]:
    """The default ring: sensor i at bearing i * 360/count deg, on the outline."""
    ring = []
    for i in range(count):
        bearing = math.radians(i * 360.0 / count)
        # Keep bearings in (-pi, pi], as the reference controller measures theta
        # (docs/design.md#reference-controller).
        if bearing > math.pi:
            bearing -= 2.0 * math.pi
        x, y = outline_point_at_bearing(bearing, length, width)
        ring.append(SensorSpec(index=i, bearing=bearing, x=x, y=y, fov=fov))
    return ring
