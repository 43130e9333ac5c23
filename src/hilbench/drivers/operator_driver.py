"""The maze operator (paper V-B): follows a waypoint route by pure pursuit."""

from __future__ import annotations

from typing import Any

from hilbench.drivers.base import Driver, DriverView, Limits
from hilbench.drivers.route import FollowSettings, RouteFollower, read_follow_settings
from hilbench.drivers.spec import SpecReader


class OperatorDriver(Driver):
    """Drives the route at `speed`, aiming `lookahead` metres ahead along it.

    The scenario's waypoints carry the avoidance pattern (e.g. left, right, left, right
    round the maze's cylinders); the operator does not look at obstacles, which is what
    lets the assistive controller's contribution show.
    """

    def __init__(self, settings: FollowSettings, limits: Limits, params: dict[str, Any]) -> None:
        self.follower = RouteFollower(settings, limits)
        self.params = params

    @property
    def arrived(self) -> bool:
        """Whether it has reached the last waypoint (it then holds the stick released)."""
        return self.follower.arrived

    def settled(self, t: float) -> bool:
        """Once arrived it holds the stick released for good."""
        return self.arrived

    def demand(self, view: DriverView) -> tuple[float, float]:
        """The pure-pursuit demand from the chair's current pose."""
        return self.follower.command(view)


def build(reader: SpecReader, *, seed: int, limits: Limits) -> OperatorDriver:
    """An operator from its spec (deterministic: the seed is unused)."""
    del seed
    # 0.8 v_max: brisk but with headroom for the pursuit arc inside the ellipse.
    settings = read_follow_settings(reader, limits, speed=0.8 * limits.v_max)
    return OperatorDriver(settings, limits, reader.finish("operator"))
