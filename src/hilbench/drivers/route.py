"""A waypoint route and pure-pursuit tracking of it (shared by the route-following drivers)."""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hilbench.drivers.base import DriverView, Limits, wrap_angle
from hilbench.drivers.spec import SpecReader


class Route:
    """A polyline through waypoints, with a progress marker that only moves forward.

    Progress is the arc length of the chair's projection onto the path, searched only a
    little ahead of where it was, so a route that doubles back (a maze) is followed leg
    by leg instead of jumping to a later leg that happens to pass nearby.
    """

    def __init__(self, points: Sequence[tuple[float, float]]) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError("a route needs at least two (x, y) points")
        # Repeated points make zero-length legs with no direction; drop them.
        keep = np.r_[True, np.any(np.diff(pts, axis=0) != 0.0, axis=1)]
        self.points = pts[keep]
        if len(self.points) < 2:
            raise ValueError("a route needs two distinct points")
        legs = np.diff(self.points, axis=0)
        self.leg_lengths = np.hypot(legs[:, 0], legs[:, 1])
        self.cumulative = np.r_[0.0, np.cumsum(self.leg_lengths)]
        self.length = float(self.cumulative[-1])
        self.progress = 0.0
        # The same numbers as Python floats: the per-step scalar arithmetic below is the
        # same IEEE arithmetic either way, and several times cheaper without numpy scalars.
        self._points: list[tuple[float, float]] = [(float(px), float(py))
                                                   for px, py in self.points.tolist()]
        self._legs: list[float] = self.leg_lengths.tolist()
        self._cumulative: list[float] = self.cumulative.tolist()

    def point_at(self, s: float) -> tuple[float, float]:
        """The point at arc length `s` (clamped to the route's ends)."""
        s = min(max(s, 0.0), self.length)
        i = min(bisect.bisect_right(self._cumulative, s) - 1, len(self._legs) - 1)
        u = (s - self._cumulative[i]) / self._legs[i]
        a, b = self._points[i], self._points[i + 1]
        return a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])

    def update_progress(self, x: float, y: float, window: float) -> float:
        """Advance progress to the chair's projection within `window` metres ahead; return it."""
        best_s, best_d = self.progress, math.inf
        points, cumulative = self._points, self._cumulative
        for i, length in enumerate(self._legs):
            s0 = cumulative[i]
            if s0 + length < self.progress or s0 > self.progress + window:
                continue
            a, b = points[i], points[i + 1]
            u = ((x - a[0]) * (b[0] - a[0]) + (y - a[1]) * (b[1] - a[1])) / (length * length)
            u = min(1.0, max(0.0, u))
            s = min(max(s0 + u * length, self.progress), self.progress + window)
            px, py = self.point_at(s)
            d = math.hypot(x - px, y - py)
            if d < best_d:
                best_s, best_d = s, d
        self.progress = max(self.progress, best_s)
        return self.progress


@dataclass(frozen=True)
class PursuitTarget:
    """Where pure pursuit aims: curvature to the lookahead point, and what is left."""

    curvature: float  # 1/m, positive turns counter-clockwise
    bearing: float  # rad, lookahead point relative to heading
    remaining: float  # m along the route to its end
    goal_distance: float  # m, straight line to the last point


def pursue(
    route: Route, x: float, y: float, heading: float, lookahead: float
) -> PursuitTarget:
    """Pure pursuit: the arc through the chair's pose and the point `lookahead` ahead."""
    s = route.update_progress(x, y, window=2.0 * lookahead)
    gx, gy = route.point_at(s + lookahead)
    dx, dy = gx - x, gy - y
    distance = math.hypot(dx, dy)
    bearing = wrap_angle(math.atan2(dy, dx) - heading) if distance > 1e-9 else 0.0
    # kappa = 2 sin(alpha) / L_d; the floor keeps the arc finite when the point is close.
    curvature = 2.0 * math.sin(bearing) / max(distance, 0.25 * lookahead)
    end = route._points[-1]
    return PursuitTarget(
        curvature=curvature,
        bearing=bearing,
        remaining=route.length - s,
        goal_distance=math.hypot(end[0] - x, end[1] - y),
    )


@dataclass(frozen=True)
class FollowSettings:
    """How a route follower drives: see the README for each parameter's meaning."""

    waypoints: tuple[tuple[float, float], ...]
    speed: float  # m/s cruising
    lookahead: float  # m along the route
    goal_tolerance: float  # m from the last waypoint counts as arrived
    arrive_distance: float  # m before the end where it starts slowing
    turn_in_place: float  # deg: aim point further off the heading than this -> pivot
    turn_rate: float  # rad/s while pivoting


def read_follow_settings(reader: SpecReader, limits: Limits, *, speed: float) -> FollowSettings:
    """Read the parameters every route follower shares (validated, defaults filled)."""
    return FollowSettings(
        waypoints=tuple(reader.waypoints("waypoints")),
        speed=reader.number("speed", speed, gt=0, le=limits.v_max, unit="m/s"),
        lookahead=reader.number("lookahead", 0.8, gt=0, unit="m"),
        goal_tolerance=reader.number("goal_tolerance", 0.3, gt=0, unit="m"),
        arrive_distance=reader.number("arrive_distance", 1.0, ge=0, unit="m"),
        turn_in_place=reader.number("turn_in_place", 90.0, gt=0, le=180, unit="deg"),
        turn_rate=reader.number(
            "turn_rate", 0.5 * limits.w_max, gt=0, le=limits.w_max, unit="rad/s"
        ),
    )


class RouteFollower:
    """Pure pursuit along [start pose, *waypoints]; stops for good once it has arrived."""

    #: The slowest it crawls while arriving, as a fraction of `speed`, so it still gets there.
    ARRIVE_FLOOR = 0.2

    def __init__(self, settings: FollowSettings, limits: Limits) -> None:
        self.settings = settings
        self.limits = limits
        self.route: Route | None = None
        self.arrived = False
        self.last_aim: PursuitTarget | None = None

    def command(self, view: DriverView) -> tuple[float, float]:
        """The (v, w) that tracks the route from `view`'s pose, inside the ellipse."""
        cfg = self.settings
        if self.route is None:
            # The route starts where the chair is, so the first leg leads to waypoint 1.
            points = [(view.x, view.y), *cfg.waypoints]
            if all(p == points[0] for p in points):
                self.arrived = True  # every waypoint is where it already stands
            else:
                self.route = Route(points)
        if self.arrived or self.route is None:
            return 0.0, 0.0
        aim = pursue(self.route, view.x, view.y, view.heading, cfg.lookahead)
        self.last_aim = aim
        if aim.goal_distance <= cfg.goal_tolerance and aim.remaining <= cfg.lookahead:
            self.arrived = True
            return 0.0, 0.0
        if abs(aim.bearing) > math.radians(cfg.turn_in_place):
            return 0.0, math.copysign(cfg.turn_rate, aim.bearing)
        v = cfg.speed
        if cfg.arrive_distance > 0.0:
            v *= min(1.0, max(self.ARRIVE_FLOOR, aim.goal_distance / cfg.arrive_distance))
        # Radial clipping keeps w/v, i.e. the pursuit arc, when the turn is too sharp.
        return self.limits.clip(v, aim.curvature * v)
