"""The expert: follows a route with a smooth hand and slows for what is in its way."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from hilbench.drivers.base import Driver, DriverView, Limits, SimTime
from hilbench.drivers.perception import free_run
from hilbench.drivers.route import FollowSettings, RouteFollower, read_follow_settings
from hilbench.drivers.spec import SpecReader

#: Aim point this far off the heading while blocked: pivot toward it to find a free arc.
_PIVOT_WHEN_BLOCKED = math.radians(5.0)


@dataclass(frozen=True)
class Caution:
    """Speed from the free run along the arc the chair is about to drive (see free_run)."""

    corridor: float  # m: half-width of the band that must stay clear
    stop_distance: float  # m of free run: standstill at or below this
    slow_distance: float  # m of free run: full speed beyond this

    def speed_cap(self, view: DriverView, curvature: float, speed: float) -> float:
        """`speed` scaled down linearly from `slow_distance` to 0 at `stop_distance`."""
        run = free_run(
            view.x, view.y, view.heading, curvature, view.obstacles,
            corridor=self.corridor, horizon=self.slow_distance,
        )
        share = (run - self.stop_distance) / (self.slow_distance - self.stop_distance)
        return speed * min(1.0, max(0.0, share))


def read_caution(reader: SpecReader, *, corridor: float, stop: float, slow: float) -> Caution:
    """The obstacle-caution parameters, validated."""
    corridor_m = reader.number("corridor", corridor, gt=0, unit="m")
    stop_distance = reader.number("stop_distance", stop, ge=0, unit="m")
    slow_distance = reader.number(
        "slow_distance", max(slow, stop_distance + 0.5), gt=stop_distance, unit="m",
        bound_name="stop_distance",
    )
    return Caution(corridor_m, stop_distance, slow_distance)


def cautious_command(
    follower: RouteFollower, caution: Caution, view: DriverView
) -> tuple[float, float]:
    """The route follower's demand, slowed (keeping its arc) for what is in the way.

    Blocked with the aim point off to one side, it pivots toward it: the straighter arc
    may be free, and a careful driver looks for the way round rather than freezing.
    """
    v, w = follower.command(view)
    if v <= 0.0:
        return v, w  # pivoting or arrived: nothing to run into
    cap = caution.speed_cap(view, w / v, follower.settings.speed)
    if v <= cap:
        return v, w
    if cap == 0.0:
        aim = follower.last_aim
        if aim is not None and abs(aim.bearing) > _PIVOT_WHEN_BLOCKED:
            return 0.0, math.copysign(follower.settings.turn_rate, aim.bearing)
        return 0.0, 0.0
    scale = cap / v
    return v * scale, w * scale


class ExpertDriver(Driver):
    """Pure pursuit of the route, slowed by `Caution`, through a first-order hand.

    `smoothing` is the hand's time constant: the stick moves toward the intended
    deflection as a first-order lag (exact in sim time). Defaults: a 0.45 m corridor is
    the 0.66 m chair's half-width plus 0.12 m; a 0.3 m stop distance leaves the centre
    0.75 m from a wall head-on, 0.2 m in front of a 1.10 m chair's bumper.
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
        """The smoothed, obstacle-aware pursuit demand."""
        dt = self._clock.step(view.t)
        v, w = cautious_command(self.follower, self.caution, view)
        target = (v / self.limits.v_max, w / self.limits.w_max)
        gain = 1.0 if self.smoothing == 0.0 else 1.0 - math.exp(-dt / self.smoothing)
        self._stick = tuple(s + gain * (g - s) for s, g in zip(self._stick, target, strict=True))
        return self.limits.from_deflection(*self._stick)


def build(reader: SpecReader, *, seed: int, limits: Limits) -> ExpertDriver:
    """An expert from its spec (deterministic: the seed is unused)."""
    del seed
    settings = read_follow_settings(reader, limits, speed=0.7 * limits.v_max)
    caution = read_caution(reader, corridor=0.45, stop=0.3, slow=1.5)
    smoothing = reader.number("smoothing", 0.3, ge=0, unit="s")
    return ExpertDriver(settings, caution, smoothing, limits, reader.finish("expert"))
