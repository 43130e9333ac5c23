"""The expert: follows a route with a smooth hand and slows for what is ahead."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from bench.drivers.base import Driver, DriverView, Limits, SimTime
from bench.drivers.perception import nearest_ahead
from bench.drivers.route import FollowSettings, RouteFollower, read_follow_settings
from bench.drivers.spec import SpecReader


@dataclass(frozen=True)
class Caution:
    """Speed cap from the nearest obstacle inside the forward cone (centre-to-surface)."""

    slow_distance: float  # m: full speed beyond this
    stop_distance: float  # m: standstill at or inside this
    ahead_angle: float  # deg: cone half-angle about the heading

    def speed_cap(self, view: DriverView, speed: float) -> float:
        """`speed` scaled down linearly from `slow_distance` to 0 at `stop_distance`."""
        d = nearest_ahead(
            view.x, view.y, view.heading, view.obstacles, math.radians(self.ahead_angle),
            max_range=self.slow_distance,
        )
        share = (d - self.stop_distance) / (self.slow_distance - self.stop_distance)
        return speed * min(1.0, max(0.0, share))


def read_caution(
    reader: SpecReader, *, slow: float, stop: float, ahead: float
) -> Caution:
    """The obstacle-caution parameters, validated."""
    stop_distance = reader.number("stop_distance", stop, ge=0, unit="m")
    slow_distance = reader.number(
        "slow_distance", max(slow, stop_distance + 0.5), gt=stop_distance, unit="m",
        bound_name="stop_distance",
    )
    ahead_angle = reader.number("ahead_angle", ahead, gt=0, le=90, unit="deg")
    return Caution(slow_distance, stop_distance, ahead_angle)


class ExpertDriver(Driver):
    """Pure pursuit of the route, capped by `Caution`, through a first-order hand.

    `smoothing` is the hand's time constant: the stick moves toward the intended
    deflection as a first-order lag (exact in sim time, so any query rate gives the same
    path). Defaults assume the chair's centre: 0.75 m stop distance leaves 0.2 m in front
    of a 1.10 m-long chair; the 30 deg cone covers the chair's swept width a metre out.
    """

    def __init__(
        self,
        settings: FollowSettings,
        caution: Caution,
        smoothing: float,
        limits: Limits,
        params: dict[str, Any],
    ) -> None:
        self.follower = RouteFollower(settings, limits)
        self.caution = caution
        self.smoothing = smoothing
        self.limits = limits
        self.params = params
        self._clock = SimTime()
        self._stick = (0.0, 0.0)

    @property
    def arrived(self) -> bool:
        """Whether it has reached the last waypoint."""
        return self.follower.arrived

    def demand(self, view: DriverView) -> tuple[float, float]:
        """The smoothed, obstacle-capped pursuit demand."""
        dt = self._clock.step(view.t)
        cap = self.caution.speed_cap(view, self.follower.settings.speed)
        v, w = self.follower.command(view, speed_cap=cap)
        target = (v / self.limits.v_max, w / self.limits.w_max)
        gain = 1.0 if self.smoothing == 0.0 else 1.0 - math.exp(-dt / self.smoothing)
        self._stick = tuple(s + gain * (g - s) for s, g in zip(self._stick, target, strict=True))
        return self.limits.from_deflection(*self._stick)


def build(reader: SpecReader, *, seed: int, limits: Limits) -> ExpertDriver:
    """An expert from its spec (deterministic: the seed is unused)."""
    del seed
    settings = read_follow_settings(reader, limits, speed=0.7 * limits.v_max)
    caution = read_caution(reader, slow=1.5, stop=0.75, ahead=30.0)
    smoothing = reader.number("smoothing", 0.3, ge=0, unit="s")
    return ExpertDriver(settings, caution, smoothing, limits, reader.finish("expert"))
