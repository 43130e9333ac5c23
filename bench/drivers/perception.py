"""What a driver perceives of the world: the nearest obstacle surface point.

Obstacles are duck-typed on `bench.world.geometry`'s attribute names (Circle: x, y,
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


def nearest_point(x: float, y: float, obstacles: Iterable[object]) -> NearestPoint | None:
    """The obstacle surface point nearest to (x, y), or None when there are no obstacles.

    Distance 0 means (x, y) is inside an obstacle (a circle, a thick wall or a polygon).
    """
    best: NearestPoint | None = None
    for obstacle in obstacles:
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
        if best is None or d < best.distance:
            best = NearestPoint(qx, qy, d)
    return best


_CIRCLE_SIDES = 24
_PROUD = 1.0 / math.cos(math.pi / _CIRCLE_SIDES) - 1.0


def _edges(obstacle: object) -> list[tuple[float, float, float, float]]:
    if hasattr(obstacle, "radius"):
        cx, cy, r = float(obstacle.x), float(obstacle.y), float(obstacle.radius)
        # Circumscribed polygon: never reports a circle farther away than it is.
        rc = r / math.cos(math.pi / _CIRCLE_SIDES)
        angles = [2.0 * math.pi * k / _CIRCLE_SIDES for k in range(_CIRCLE_SIDES)]
        pts = [(cx + rc * math.cos(a), cy + rc * math.sin(a)) for a in angles]
    elif hasattr(obstacle, "x0"):
        return [(float(obstacle.x0), float(obstacle.y0), float(obstacle.x1), float(obstacle.y1))]
    elif hasattr(obstacle, "points"):
        pts = [(float(p[0]), float(p[1])) for p in obstacle.points]
    else:
        _closest_on_obstacle(0.0, 0.0, obstacle)  # raises the descriptive TypeError
        return []
    return [(a[0], a[1], b[0], b[1]) for a, b in zip(pts, [*pts[1:], pts[0]], strict=True)]


def nearest_ahead(
    x: float,
    y: float,
    heading: float,
    obstacles: Iterable[object],
    half_angle: float,
    max_range: float = math.inf,
) -> float:
    """Distance to the nearest obstacle surface inside the forward cone (inf if none).

    The cone is `half_angle` (rad, at most pi/2) either side of `heading`; each edge is
    clipped to it, so a wall running across the cone counts where it crosses, not only
    where its own nearest point happens to lie. A thick wall counts from its surface
    (its core's distance less half the thickness, slightly conservative near the cone's
    edges). Obstacles wholly beyond `max_range` are skipped (the answer is then inf), which
    is what keeps this cheap in a big world.
    """
    if not 0.0 < half_angle <= math.pi / 2:
        raise ValueError(f"half_angle must be in (0, pi/2] (got {half_angle})")
    # The cone as two half-planes through the chair's centre, normals pointing inside.
    normals = [
        (math.sin(heading + half_angle), -math.cos(heading + half_angle)),
        (-math.sin(heading - half_angle), math.cos(heading - half_angle)),
    ]
    best = math.inf
    for obstacle in obstacles:
        qx, qy = _closest_on_obstacle(x, y, obstacle)
        # The circumscribed polygon stands proud of a circle by this much at its corners.
        proud = float(obstacle.radius) * _PROUD if hasattr(obstacle, "radius") else 0.0
        if math.hypot(qx - x, qy - y) - _skin(obstacle) - proud >= min(max_range, best):
            continue  # no point of it can be nearer than its nearest point
        for x0, y0, x1, y1 in _edges(obstacle):
            lo, hi = 0.0, 1.0
            ax, ay, dx, dy = x0 - x, y0 - y, x1 - x0, y1 - y0
            for nx, ny in normals:
                # Cyrus-Beck clip of a + u d against n . p >= 0.
                num, den = nx * ax + ny * ay, nx * dx + ny * dy
                if den == 0.0:
                    if num < 0.0:
                        lo, hi = 1.0, 0.0
                    continue
                u = -num / den
                if den > 0.0:
                    lo = max(lo, u)
                else:
                    hi = min(hi, u)
            if lo > hi:
                continue
            qx, qy = _closest_on_segment(
                x, y, x0 + lo * dx, y0 + lo * dy, x0 + hi * dx, y0 + hi * dy
            )
            best = min(best, max(0.0, math.hypot(qx - x, qy - y) - _skin(obstacle)))
    return best
