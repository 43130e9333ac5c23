"""What a driver perceives of the world: the nearest obstacle surface point.

Obstacles are duck-typed on `hilbench.world.geometry`'s attribute names (Circle: x, y,
radius; Segment: x0, y0, x1, y1; Polygon: points), so drivers need nothing else from it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class NearestPoint:
    """The closest obstacle surface point to the chair's centre, and how far it is."""

    x: float
    y: float
    distance: float  # m, centre to surface; 0 if the centre is inside a circle


def _closest_on_segment(
    px: float, py: float, x0: float, y0: float, x1: float, y1: float
) -> tuple[float, float]:
    dx, dy = x1 - x0, y1 - y0
    length2 = dx * dx + dy * dy
    if length2 == 0.0:
        return x0, y0
    u = min(1.0, max(0.0, ((px - x0) * dx + (py - y0) * dy) / length2))
    return x0 + u * dx, y0 + u * dy


def _closest_on_obstacle(px: float, py: float, obstacle: object) -> tuple[float, float]:
    if hasattr(obstacle, "radius"):
        cx, cy, r = float(obstacle.x), float(obstacle.y), float(obstacle.radius)
        d = math.hypot(px - cx, py - cy)
        if d == 0.0:
            return cx + r, cy
        return cx + (px - cx) * r / d, cy + (py - cy) * r / d
    if hasattr(obstacle, "x0"):
        return _closest_on_segment(
            px, py, float(obstacle.x0), float(obstacle.y0), float(obstacle.x1), float(obstacle.y1)
        )
    if hasattr(obstacle, "points"):
        pts: Sequence[Sequence[float]] = obstacle.points
        if len(pts) == 0:
            raise ValueError("polygon obstacle has no points")
        best = (float(pts[0][0]), float(pts[0][1]))
        best_d = math.inf
        # Closed outline: the last vertex joins the first.
        for (ax, ay), (bx, by) in zip(pts, [*pts[1:], pts[0]], strict=True):
            qx, qy = _closest_on_segment(px, py, ax, ay, bx, by)
            d = math.hypot(px - qx, py - qy)
            if d < best_d:
                best, best_d = (qx, qy), d
        return best
    raise TypeError(
        f"unsupported obstacle {type(obstacle).__name__}: expected a Circle (x, y, radius), "
        "Segment (x0, y0, x1, y1) or Polygon (points)"
    )


def _inside_polygon(px: float, py: float, points: Sequence[Sequence[float]]) -> bool:
    inside = False
    n = len(points)
    for i in range(n):
        (ax, ay), (bx, by) = points[i], points[(i + 1) % n]
        if (ay > py) != (by > py) and px < ax + (py - ay) * (bx - ax) / (by - ay):
            inside = not inside
    return inside


def _skin(obstacle: object) -> float:
    """How far the surface lies outside the obstacle's core: a wall's half thickness."""
    if hasattr(obstacle, "x0"):
        return 0.5 * float(getattr(obstacle, "thickness", 0.0) or 0.0)
    return 0.0


def surface_point(x: float, y: float, obstacle: object) -> NearestPoint:
    """The point of one obstacle's surface nearest to (x, y); distance 0 when inside it."""
    qx, qy = _closest_on_obstacle(x, y, obstacle)
    d = math.hypot(qx - x, qy - y)
    skin = _skin(obstacle)
    if skin > 0.0 and d > 0.0:
        # The capsule's surface is `skin` nearer along the same line.
        share = min(skin, d) / d
        qx, qy, d = qx + (x - qx) * share, qy + (y - qy) * share, max(0.0, d - skin)
    elif skin > 0.0:
        d = 0.0
    if hasattr(obstacle, "radius"):
        if math.hypot(x - float(obstacle.x), y - float(obstacle.y)) < float(obstacle.radius):
            d = 0.0
    elif hasattr(obstacle, "points") and _inside_polygon(x, y, obstacle.points):
        d = 0.0
    return NearestPoint(qx, qy, d)


def nearest_point(x: float, y: float, obstacles: Iterable[object]) -> NearestPoint | None:
    """The obstacle surface point nearest to (x, y), or None when there are no obstacles.

    Distance 0 means (x, y) is inside an obstacle (a circle, a thick wall or a polygon).
    """
    best: NearestPoint | None = None
    for obstacle in obstacles:
        point = surface_point(x, y, obstacle)
        if best is None or point.distance < best.distance:
            best = point
    return best


def arc_point(
    x: float, y: float, heading: float, curvature: float, s: float
) -> tuple[float, float, float]:
    """The pose after driving arc length `s` at constant `curvature` (1/m) from (x, y, heading)."""
    if abs(curvature * s) < 1e-9:
        return x + s * math.cos(heading), y + s * math.sin(heading), heading
    end = heading + curvature * s
    return (
        x + (math.sin(end) - math.sin(heading)) / curvature,
        y - (math.cos(end) - math.cos(heading)) / curvature,
        end,
    )


#: A surface point counts as in the way only within this angle of the direction of travel;
#: wider than that it is beside the corridor (a wall the chair runs along), not across it.
IN_THE_WAY = math.radians(75.0)


def free_run(
    x: float,
    y: float,
    heading: float,
    curvature: float,
    obstacles: Sequence[object],
    *,
    corridor: float,
    horizon: float,
    step: float = 0.1,
) -> float:
    """How far the chair can drive along its arc before something is in its way (m).

    Walks the arc of constant `curvature` from the pose in `step`s up to `horizon`; the
    way is blocked at the first point with an obstacle surface closer than `corridor`
    (a half-width: the chair's plus a margin) that lies ahead of that point, within
    75 deg of the direction of travel. Returns inf when the arc is free to the horizon;
    an obstacle straight ahead at centre distance D gives about D - corridor.
    """
    if corridor <= 0.0 or horizon <= 0.0 or step <= 0.0:
        raise ValueError("corridor, horizon and step must be > 0")
    reach = horizon + corridor
    # Nothing farther than the arc's length plus the corridor can touch it.
    near = [o for o in obstacles if surface_point(x, y, o).distance <= reach]
    if not near:
        return math.inf
    steps = math.ceil(horizon / step)
    for i in range(steps + 1):
        s = min(i * step, horizon)
        px, py, direction = arc_point(x, y, heading, curvature, s)
        for obstacle in near:
            point = surface_point(px, py, obstacle)
            if point.distance >= corridor:
                continue
            if point.distance == 0.0:
                return s
            bearing = math.atan2(point.y - py, point.x - px) - direction
            if abs(math.remainder(bearing, 2.0 * math.pi)) <= IN_THE_WAY:
                return s
    return math.inf
