"""The naughty child: aims the chair at the nearest obstacle and pushes the stick to the gate."""

from __future__ import annotations

import math
from typing import Any

from hilbench.drivers.base import Driver, DriverView, Limits, wrap_angle
from hilbench.drivers.perception import nearest_point
from hilbench.drivers.spec import SpecReader


class NaughtyChildDriver(Driver):
    """Turns toward the nearest obstacle surface point at full deflection, full forward.

    The stick is always on the ellipse's boundary: the turn share is `turn_gain` times the
    bearing error (saturating), the rest goes to forward speed. An obstacle behind the
    chair makes it pivot toward it on the spot, or with `reverse` back into it. With no
    obstacle in the world it drives straight ahead flat out.
    """

    def __init__(self, limits: Limits, turn_gain: float, reverse: bool, params: dict[str, Any]):
        self.limits = limits
        self.turn_gain = turn_gain
        self.reverse = reverse
        self.params = params

    def demand(self, view: DriverView) -> tuple[float, float]:
        """Full deflection toward the nearest obstacle."""
        target = nearest_point(view.x, view.y, view.obstacles)
        if target is None or target.distance == 0.0:
            bearing = 0.0
        else:
            bearing = wrap_angle(math.atan2(target.y - view.y, target.x - view.x) - view.heading)
        if abs(bearing) <= math.pi / 2:
            a_w = max(-1.0, min(1.0, self.turn_gain * bearing))
            a_v = math.sqrt(max(0.0, 1.0 - a_w * a_w))
        elif self.reverse:
            # Steer the rear at it: turning counter-clockwise swings the rear the same way.
            rear_bearing = wrap_angle(bearing - math.pi)
            a_w = max(-1.0, min(1.0, self.turn_gain * rear_bearing))
            a_v = -math.sqrt(max(0.0, 1.0 - a_w * a_w))
        else:
            a_v, a_w = 0.0, math.copysign(1.0, bearing)
        return self.limits.from_deflection(a_v, a_w)


def build(reader: SpecReader, *, seed: int, limits: Limits) -> NaughtyChildDriver:
    """A naughty child from its spec (deterministic: the seed is unused)."""
    del seed
    turn_gain = reader.number("turn_gain", 2.0, gt=0, unit="1/rad")
    reverse = reader.flag("reverse", False)
    return NaughtyChildDriver(limits, turn_gain, reverse, reader.finish("naughty_child"))
