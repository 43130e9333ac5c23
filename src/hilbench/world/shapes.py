"""Obstacle shapes and small polygon helpers (docs/design.md#physics-and-geometry).

World frame: metres, x and y in the floor plane.

Every obstacle is a *rounded core*: a core set (a point, a segment or a
solid polygon) grown by a radius.

* ``Circle``: a point core grown by ``radius`` (the paper's cylinders).
* ``Segment``: a wall. ``thickness`` is its full width and makes it a
  *capsule* (the segment grown by ``thickness / 2``, so its ends are
  rounded); a wall of thickness 0 is the bare segment.
* ``Polygon``: a solid polygon, convex or not (simple: no self-crossing
  edges). The chair inside a polygon collides with it; build rooms from
  ``Segment`` walls.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

EPS = 1e-12


def _finite(value: float, field: str, shape: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{shape}.{field} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{shape}.{field} must be finite, got {value!r}")
    return number


@dataclass(frozen=True)
class Circle:
    """A vertical cylinder seen from above: centre (x, y), radius in metres."""

    x: float
    y: float
    radius: float
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", _finite(self.x, "x", "Circle"))
        object.__setattr__(self, "y", _finite(self.y, "y", "Circle"))
        radius = _finite(self.radius, "radius", "Circle")
        if radius <= 0.0:
            raise ValueError(f"Circle.radius must be > 0 m, got {radius}")
        object.__setattr__(self, "radius", radius)


@dataclass(frozen=True)
class Segment:
    """A wall from (x0, y0) to (x1, y1); ``thickness`` > 0 makes it a capsule that wide."""

    x0: float
    y0: float
    x1: float
    y1: float
    thickness: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        for field in ("x0", "y0", "x1", "y1"):
            object.__setattr__(self, field, _finite(getattr(self, field), field, "Segment"))
        thickness = _finite(self.thickness, "thickness", "Segment")
        if thickness < 0.0:
            raise ValueError(f"Segment.thickness must be >= 0 m, got {thickness}")
        object.__setattr__(self, "thickness", thickness)
        if math.hypot(self.x1 - self.x0, self.y1 - self.y0) <= 1e-9:
            raise ValueError(
                "Segment has zero length: (x0, y0) equals (x1, y1); use a Circle for a post"
            )


@dataclass(frozen=True)
class Polygon:
    """A solid polygon, its vertices in order (either winding); closed implicitly."""

    points: tuple[tuple[float, float], ...]
    name: str = ""

    def __post_init__(self) -> None:
        try:
            raw = list(self.points)
        except TypeError:
            raise ValueError("Polygon.points must be a sequence of (x, y) pairs") from None
        points = []
        for k, point in enumerate(raw):
            try:
                px, py = point
            except (TypeError, ValueError):
                raise ValueError(
                    f"Polygon.points[{k}] must be an (x, y) pair, got {point!r}"
                ) from None
            points.append((_finite(px, f"points[{k}].x", "Polygon"),
                           _finite(py, f"points[{k}].y", "Polygon")))
        if len(points) >= 2 and points[0] == points[-1]:
            points.pop()  # an explicitly closed ring repeats its first vertex
        if len(points) < 3:
            raise ValueError(f"Polygon.points needs at least 3 vertices, got {len(points)}")
        for k in range(len(points)):
            if points[k] == points[k - 1]:
                raise ValueError(
                    f"Polygon.points[{k}] repeats the vertex before it; drop the duplicate"
                )
        object.__setattr__(self, "points", tuple(points))
        crossing = _self_crossing(np.asarray(points))
        if crossing is not None:
            i, j = crossing
            raise ValueError(
                f"Polygon.points edges {i} and {j} cross; a polygon must be simple "
                "(split it into several polygons)"
            )
        area = signed_area(np.asarray(points))
        if abs(area) <= 1e-12:
            raise ValueError("Polygon.points encloses no area (collinear vertices)")


Obstacle = Circle | Segment | Polygon


# --- small polygon helpers -------------------------------------------------


@functools.lru_cache(maxsize=32)
def next_index(n: int) -> np.ndarray:
    """[1, 2, ..., n-1, 0]: each vertex's successor around a closed polygon."""
    nxt = np.roll(np.arange(n), -1)
    nxt.flags.writeable = False  # shared by the cache
    return nxt


def signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    nxt = next_index(len(points))
    return 0.5 * float(np.dot(x, y[nxt]) - np.dot(x[nxt], y))


def cross2(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def _segments_intersect(p0, p1, q0, q1) -> bool:
    d1, d2 = cross2(q0, q1, p0), cross2(q0, q1, p1)
    d3, d4 = cross2(p0, p1, q0), cross2(p0, p1, q1)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 < 0 and d3 * d4 < 0:
        return True
    # Collinear or touching: any endpoint on the other segment.
    for a, b, c in ((q0, q1, p0), (q0, q1, p1), (p0, p1, q0), (p0, p1, q1)):
        if abs(float(cross2(a, b, c))) <= 1e-12 and _on_box(a, b, c):
            return True
    return False


def _on_box(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
    return bool(
        min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12
        and min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12
    )


def _self_crossing(points: np.ndarray) -> tuple[int, int] | None:
    n = len(points)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a vertex by construction
            if _segments_intersect(points[i], points[(i + 1) % n], points[j], points[(j + 1) % n]):
                return i, j
    return None


def is_convex(points: np.ndarray) -> bool:
    """True if the closed polygon (either winding) turns the same way at every vertex."""
    nxt = next_index(len(points))
    turns = cross2(points, points[nxt], points[nxt[nxt]])
    return bool(np.all(turns >= -1e-12) or np.all(turns <= 1e-12))


def ccw(points: np.ndarray) -> np.ndarray:
    return points if signed_area(points) > 0 else points[::-1].copy()


def ear_clip(points: np.ndarray) -> list[list[int]]:
    """Triangles (vertex index triples, CCW) of a simple CCW polygon."""
    remaining = list(range(len(points)))
    triangles: list[list[int]] = []
    while len(remaining) > 3:
        n = len(remaining)
        for k in range(n):
            ia, ib, ic = remaining[k - 1], remaining[k], remaining[(k + 1) % n]
            a, b, c = points[ia], points[ib], points[ic]
            if float(cross2(a, b, c)) <= 1e-12:
                continue  # reflex or flat corner: not an ear
            others = [points[m] for m in remaining if m not in (ia, ib, ic)]
            if others:
                o = np.array(others)
                inside = (cross2(a, b, o) >= -1e-12) & (cross2(b, c, o) >= -1e-12) & (
                    cross2(c, a, o) >= -1e-12
                )
                if inside.any():
                    continue
            triangles.append([ia, ib, ic])
            del remaining[k]
            break
        else:  # numerically degenerate remainder: fan it rather than loop forever
            break
    if len(remaining) >= 3:
        triangles.extend([remaining[0], remaining[k], remaining[k + 1]]
                         for k in range(1, len(remaining) - 1))
    return triangles


def merge_convex(points: np.ndarray, pieces: list[list[int]]) -> list[list[int]]:
    """Hertel-Mehlhorn: drop diagonals while the merged neighbours stay convex.

    Fewer pieces make the exact depth of a non-convex polygon cheaper.
    """
    merged = True
    while merged:
        merged = False
        for p in range(len(pieces)):
            for q in range(p + 1, len(pieces)):
                joined = _join(pieces[p], pieces[q])
                if joined is not None and is_convex(points[joined]):
                    pieces[p] = joined
                    del pieces[q]
                    merged = True
                    break
            if merged:
                break
    return pieces


def _join(p: list[int], q: list[int]) -> list[int] | None:
    """The CCW union of two CCW index rings that share an edge (u, v) in p, (v, u) in q."""
    for i in range(len(p)):
        u, v = p[i], p[(i + 1) % len(p)]
        for j in range(len(q)):
            if q[j] == v and q[(j + 1) % len(q)] == u:
                # p from v round to u, then q's vertices strictly between u and v.
                ring_p = [p[(i + 1 + k) % len(p)] for k in range(len(p))]  # starts at v, ends at u
                inner_q = [q[(j + 2 + k) % len(q)] for k in range(len(q) - 2)]
                return ring_p + inner_q
    return None


def core_of(obstacle: Obstacle) -> tuple[np.ndarray, bool, float]:
    """The obstacle as (core vertices (K, 2), closed polygon?, radius)."""
    if isinstance(obstacle, Circle):
        return np.array([[obstacle.x, obstacle.y]]), False, obstacle.radius
    if isinstance(obstacle, Segment):
        return (
            np.array([[obstacle.x0, obstacle.y0], [obstacle.x1, obstacle.y1]]),
            False,
            0.5 * obstacle.thickness,
        )
    if isinstance(obstacle, Polygon):
        return ccw(np.array(obstacle.points, dtype=float)), True, 0.0
    raise TypeError(f"not an obstacle: {obstacle!r} (expected Circle, Segment or Polygon)")


