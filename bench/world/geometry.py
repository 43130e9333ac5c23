"""Obstacles, the chair's outline, and exact outline-to-obstacle distances (DESIGN 6).

World frame: metres, x and y in the floor plane, headings counter-clockwise
from +x, radians.

Every obstacle is a *rounded core*: a core set (a point, a segment or a
solid polygon) grown by a radius.

* ``Circle``: a point core grown by ``radius`` (the paper's cylinders).
* ``Segment``: a wall. ``thickness`` is its full width and makes it a
  *capsule* (the segment grown by ``thickness / 2``, so its ends are
  rounded); a wall of thickness 0 is the bare segment.
* ``Polygon``: a solid polygon, convex or not (simple: no self-crossing
  edges). The chair inside a polygon collides with it; build rooms from
  ``Segment`` walls.

Signed distance between the (convex) outline and an obstacle: the gap
between them when apart; when they overlap, minus the penetration depth,
the length of the shortest translation of the chair that separates them.
Both are exact for circles, walls and convex polygons (computed on the
Minkowski difference of the outline and the obstacle's core). A
non-convex polygon is split into the triangles of an ear-clipping
triangulation: its gap is the least gap to a triangle, and its depth the
distance to the boundary of the union of the triangles' Minkowski
differences, so it is exact too, and the contact points lie on the
polygon's real edges, never on a diagonal.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bench.world.ring import CHAIR_LENGTH_M, CHAIR_WIDTH_M

#: Distances below this are treated as touching (floating-point slack for the signs).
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
        area = _signed_area(np.asarray(points))
        if abs(area) <= 1e-12:
            raise ValueError("Polygon.points encloses no area (collinear vertices)")


Obstacle = Circle | Segment | Polygon


@dataclass
class Contact:
    """The nearest pair of points between the chair's outline and one obstacle.

    ``distance`` > 0 is the gap; <= 0 means touching or overlapping (minus the
    penetration depth). ``point_chair - point_obstacle == distance * normal``,
    with ``normal`` the unit direction in which moving the chair increases the
    distance fastest.
    """

    obstacle_index: int
    distance: float
    point_chair: tuple[float, float]
    point_obstacle: tuple[float, float]
    normal: tuple[float, float] = (0.0, 0.0)


def chair_outline(
    x: float,
    y: float,
    heading: float,
    length: float = CHAIR_LENGTH_M,
    width: float = CHAIR_WIDTH_M,
) -> np.ndarray:
    """The chair's rectangular outline: (4, 2) corners counter-clockwise, centred at (x, y).

    Order: front-right, front-left, rear-left, rear-right.
    """
    if not (length > 0.0 and width > 0.0):
        raise ValueError(f"chair length and width must be > 0 m, got {length} x {width}")
    half_l, half_w = 0.5 * length, 0.5 * width
    body = np.array([[half_l, -half_w], [half_l, half_w], [-half_l, half_w], [-half_l, -half_w]])
    c, s = math.cos(heading), math.sin(heading)
    rot = np.array([[c, s], [-s, c]])  # row vectors: p @ rot == R p
    return body @ rot + np.array([x, y])


# --- small polygon helpers -------------------------------------------------


@functools.lru_cache(maxsize=32)
def _next_index(n: int) -> np.ndarray:
    """[1, 2, ..., n-1, 0]: each vertex's successor around a closed polygon."""
    nxt = np.roll(np.arange(n), -1)
    nxt.flags.writeable = False  # shared by the cache
    return nxt


def _signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    nxt = _next_index(len(points))
    return 0.5 * float(np.dot(x, y[nxt]) - np.dot(x[nxt], y))


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def _segments_intersect(p0, p1, q0, q1) -> bool:
    d1, d2 = _cross(q0, q1, p0), _cross(q0, q1, p1)
    d3, d4 = _cross(p0, p1, q0), _cross(p0, p1, q1)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 < 0 and d3 * d4 < 0:
        return True
    # Collinear or touching: any endpoint on the other segment.
    for a, b, c in ((q0, q1, p0), (q0, q1, p1), (p0, p1, q0), (p0, p1, q1)):
        if abs(float(_cross(a, b, c))) <= 1e-12 and _on_box(a, b, c):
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
    nxt = _next_index(len(points))
    turns = _cross(points, points[nxt], points[nxt[nxt]])
    return bool(np.all(turns >= -1e-12) or np.all(turns <= 1e-12))


def _ccw(points: np.ndarray) -> np.ndarray:
    return points if _signed_area(points) > 0 else points[::-1].copy()


def _ear_clip(points: np.ndarray) -> list[list[int]]:
    """Triangles (vertex index triples, CCW) of a simple CCW polygon."""
    remaining = list(range(len(points)))
    triangles: list[list[int]] = []
    while len(remaining) > 3:
        n = len(remaining)
        for k in range(n):
            ia, ib, ic = remaining[k - 1], remaining[k], remaining[(k + 1) % n]
            a, b, c = points[ia], points[ib], points[ic]
            if float(_cross(a, b, c)) <= 1e-12:
                continue  # reflex or flat corner: not an ear
            others = [points[m] for m in remaining if m not in (ia, ib, ic)]
            if others:
                o = np.array(others)
                inside = (_cross(a, b, o) >= -1e-12) & (_cross(b, c, o) >= -1e-12) & (
                    _cross(c, a, o) >= -1e-12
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


def _merge_convex(points: np.ndarray, pieces: list[list[int]]) -> list[list[int]]:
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


# --- per-obstacle exact distance -------------------------------------------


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
        return _ccw(np.array(obstacle.points, dtype=float)), True, 0.0
    raise TypeError(f"not an obstacle: {obstacle!r} (expected Circle, Segment or Polygon)")


@functools.lru_cache(maxsize=4096)
def _convex_pieces(obstacle: Obstacle) -> tuple[np.ndarray, ...]:
    core, closed, _ = core_of(obstacle)
    if closed and not is_convex(core):
        return tuple(core[piece] for piece in _merge_convex(core, _ear_clip(core)))
    return (core,)


def _lowest(points: np.ndarray) -> int:
    """Index of the lowest vertex (leftmost among ties), where a CCW edge walk starts at angle 0."""
    return int(np.lexsort((points[:, 0], points[:, 1]))[0])


def _minkowski_difference(a: np.ndarray, b: np.ndarray):
    """A - B for convex CCW A and B (B may be one point or a segment's two ends).

    Returns the CCW vertices of A - B and, per vertex, the indices (i, j) with
    vertex == a[i] - b[j]: the convex-polygon edge merge, by edge angle.
    """
    n = len(a)
    if len(b) == 1:
        return a - b[0], np.arange(n), np.zeros(n, dtype=np.intp)
    c = -b  # still CCW: negation is a half turn
    m = len(c)
    i0, j0 = _lowest(a), _lowest(c)
    a_order = (i0 + np.arange(n)) % n
    c_order = (j0 + np.arange(m)) % m
    a_edges = a[a_order[_next_index(n)]] - a[a_order]
    c_edges = c[c_order[_next_index(m)]] - c[c_order]
    two_pi = 2.0 * math.pi
    a_angle = np.mod(np.arctan2(a_edges[:, 1], a_edges[:, 0]), two_pi)
    c_angle = np.mod(np.arctan2(c_edges[:, 1], c_edges[:, 0]), two_pi)
    from_a = np.argsort(np.concatenate([a_angle, c_angle]), kind="stable") < n
    steps_a = np.concatenate([[0], np.cumsum(from_a)[:-1]])
    steps_c = np.arange(n + m) - steps_a
    i_idx = (i0 + steps_a) % n
    j_idx = (j0 + steps_c) % m
    return a[i_idx] + c[j_idx], i_idx, j_idx


def _convex_contact(outline: np.ndarray, piece: np.ndarray, diff):
    """(signed core distance, point on outline, point on piece, normal) for convex sets.

    ``diff`` is ``_minkowski_difference(outline, piece)``.
    """
    hull, i_idx, j_idx = diff
    start, end = hull, hull[_next_index(len(hull))]
    edge = end - start
    length = np.hypot(edge[:, 0], edge[:, 1])
    outward = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / length[:, None]
    side = -np.einsum("ij,ij->i", outward, start)  # outward . (origin - start)
    if np.all(side <= 0.0):  # origin inside the Minkowski difference: overlap
        k = int(np.argmax(side))
        foot = -side[k] * outward[k]  # origin pushed onto edge k's line
        lam = float(np.dot(foot - start[k], edge[k]) / length[k] ** 2)
        signed = float(side[k])
        normal = -outward[k]
    else:
        lam_all = np.clip(-np.einsum("ij,ij->i", start, edge) / length**2, 0.0, 1.0)
        feet = start + lam_all[:, None] * edge
        dist = np.hypot(feet[:, 0], feet[:, 1])
        k = int(np.argmin(dist))
        lam, signed = float(lam_all[k]), float(dist[k])
        normal = feet[k] / signed if signed > EPS else -outward[k]
    k1 = (k + 1) % len(hull)
    i0, j0, i1, j1 = i_idx[k], j_idx[k], i_idx[k1], j_idx[k1]
    point_chair = outline[i0] + lam * (outline[i1] - outline[i0])
    point_core = piece[j0] + lam * (piece[j1] - piece[j0])
    return signed, point_chair, point_core, normal


def _check_outline(outline: np.ndarray) -> np.ndarray:
    outline = np.asarray(outline, dtype=float)
    if outline.ndim != 2 or outline.shape[1] != 2 or outline.shape[0] < 3:
        raise ValueError(
            f"outline must be an (N >= 3, 2) array of corners, got shape {outline.shape}; "
            "build it with chair_outline()"
        )
    if not np.all(np.isfinite(outline)):
        raise ValueError("outline has non-finite corners (NaN or inf in the chair pose?)")
    return outline


def _union_depth_contact(outline: np.ndarray, pieces: Sequence[np.ndarray], diffs: list):
    """Exact depth for a core that is a union of convex pieces (a non-convex polygon).

    The origin lies inside the union U of the pieces' Minkowski differences; the
    shortest separating push is the nearest point of U's boundary: of each
    piece's boundary, the parts no other piece's interior covers.
    """
    counts = [len(d[0]) for d in diffs]
    kmax = max(counts)
    # Every piece's edges, flattened: start, delta, owning piece.
    start = np.concatenate([d[0] for d in diffs])
    delta = np.concatenate([d[0][_next_index(len(d[0]))] - d[0] for d in diffs])
    owner = np.repeat(np.arange(len(diffs)), counts)
    # Every piece's half-planes, padded to kmax with copies of its first one.
    normals = np.zeros((len(diffs), kmax, 2))
    anchors = np.zeros((len(diffs), kmax, 2))
    for p, (verts, _, _) in enumerate(diffs):
        edge = verts[_next_index(len(verts))] - verts
        length = np.hypot(edge[:, 0], edge[:, 1])
        out = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / length[:, None]
        pad = kmax - len(verts)
        normals[p] = np.concatenate([out, np.repeat(out[:1], pad, axis=0)])
        anchors[p] = np.concatenate([verts, np.repeat(verts[:1], pad, axis=0)])
    # Cyrus-Beck, all edges (E) against all pieces (P) at once: the open parameter
    # interval of each edge strictly inside each piece.
    num = np.einsum("pkd,epkd->epk", normals, anchors[None] - start[:, None, None, :])
    den = np.einsum("pkd,ed->epk", normals, delta)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num / den
    lower = np.where(den < 0, ratio, -np.inf).max(axis=2)  # (E, P)
    upper = np.where(den > 0, ratio, np.inf).min(axis=2)
    never = np.any((np.abs(den) <= 1e-15) & (num <= 1e-12), axis=2)
    never |= owner[:, None] == np.arange(len(diffs))[None]  # an edge is not inside its own piece
    lower = np.where(never, np.inf, lower)
    upper = np.where(never, -np.inf, upper)
    # Along an edge the distance to the origin is convex in the parameter, so the
    # nearest uncovered point is the projection or an end of some covered interval.
    length2 = delta[:, 0] ** 2 + delta[:, 1] ** 2
    proj = np.clip(-np.einsum("ed,ed->e", start, delta) / length2, 0.0, 1.0)
    cand = np.concatenate(
        [proj[:, None], np.zeros((len(start), 1)), np.ones((len(start), 1)), lower, upper], axis=1
    )
    cand = np.clip(np.nan_to_num(cand, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    covered = ((lower[:, None, :] < cand[..., None]) & (cand[..., None] < upper[:, None, :])).any(
        axis=2
    )
    feet = start[:, None, :] + cand[..., None] * delta[:, None, :]
    dist = np.where(covered, np.inf, np.hypot(feet[..., 0], feet[..., 1]))
    e, c = np.unravel_index(int(np.argmin(dist)), dist.shape)
    assert np.isfinite(dist[e, c]), "a union of pieces around the origin has a boundary"
    p = int(owner[e])
    local = e - int(np.sum(counts[:p]))
    verts, i_idx, j_idx = diffs[p]
    nxt = (local + 1) % len(verts)
    t = float(cand[e, c])
    a = outline[i_idx[local]] + t * (outline[i_idx[nxt]] - outline[i_idx[local]])
    piece = pieces[p]
    b = piece[j_idx[local]] + t * (piece[j_idx[nxt]] - piece[j_idx[local]])
    foot = feet[e, c]
    depth = float(dist[e, c])
    if depth > EPS:
        normal = -foot / depth
    else:
        normal = -np.array([delta[e, 1], -delta[e, 0]]) / math.sqrt(length2[e])
    return -depth, a, b, normal


def obstacle_contact(outline: np.ndarray, obstacle: Obstacle, index: int = 0) -> Contact:
    """Exact nearest points between a convex outline and one obstacle (see module doc)."""
    outline = _ccw(_check_outline(outline))
    if not is_convex(outline):
        raise ValueError("outline must be convex (the chair is a rectangle: chair_outline())")
    _, _, radius = core_of(obstacle)
    best = None
    pieces = _convex_pieces(obstacle)
    diffs = [_minkowski_difference(outline, piece) for piece in pieces]
    for piece, diff in zip(pieces, diffs, strict=True):
        found = _convex_contact(outline, piece, diff)
        if best is None or found[0] < best[0]:
            best = found
    assert best is not None
    if best[0] < 0.0 and len(pieces) > 1:
        best = _union_depth_contact(outline, pieces, diffs)
    signed, point_chair, point_core, normal = best
    point_obstacle = point_core + radius * normal
    return Contact(
        obstacle_index=index,
        distance=signed - radius,
        point_chair=(float(point_chair[0]), float(point_chair[1])),
        point_obstacle=(float(point_obstacle[0]), float(point_obstacle[1])),
        normal=(float(normal[0]), float(normal[1])),
    )


# --- the world -------------------------------------------------------------


@dataclass(frozen=True)
class _Parts:
    """One obstacle's share of the packed arrays (cached per obstacle)."""

    verts: np.ndarray  # (V, 2) core vertices
    e0: np.ndarray  # (E, 2) core edge starts
    e1: np.ndarray  # (E, 2) core edge ends
    closed: bool  # a solid polygon
    radius: float
    discs: np.ndarray  # (D, 3) x, y, r: what a ray can hit that is round
    sides: np.ndarray  # (S, 4) x, y, dx, dy: what a ray can hit that is straight
    rounded: np.ndarray  # (P, 6) x, y, dx, dy, r, is_circle: nearest-point primitives
    box: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax, radius included


@functools.lru_cache(maxsize=4096)
def _parts(obstacle: Obstacle) -> _Parts:
    core, closed, r = core_of(obstacle)
    if closed:
        e0, e1 = core, core[_next_index(len(core))]
    else:
        e0, e1 = core[:-1], core[1:]
    if isinstance(obstacle, Circle):
        discs = np.array([[obstacle.x, obstacle.y, r]])
        sides = np.zeros((0, 4))
        rounded = np.array([[obstacle.x, obstacle.y, 0.0, 0.0, r, 1.0]])
    else:
        delta = e1 - e0
        rounded = np.column_stack([e0, delta, np.full(len(e0), r), np.zeros(len(e0))])
        if r > 0.0:  # a capsule: two end discs, two sides offset by the radius
            (x0, y0), (x1, y1) = core
            discs = np.array([[x0, y0, r], [x1, y1, r]])
            normal = np.array([-delta[0, 1], delta[0, 0]]) / math.hypot(*delta[0])
            sides = np.array([[*(e0[0] + r * normal), *delta[0]],
                              [*(e0[0] - r * normal), *delta[0]]])
        else:
            discs = np.zeros((0, 3))
            sides = np.column_stack([e0, delta])
    lo, hi = core.min(axis=0) - r, core.max(axis=0) + r
    box = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    return _Parts(core, e0, e1, closed, r, discs, sides, rounded, box)


_BASES = ("verts", "e0", "e1", "discs", "sides", "rounded")


class PackedWorld:
    """All obstacles flattened into arrays for the vectorised kernels (clearance, sonar).

    Built by ``World.packed()`` when the obstacles change. Each obstacle's part
    is cached, and moving an obstacle to one of the same layout (a walking
    person: a circle to a circle) patches its rows instead of repacking.
    """

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        self.source = tuple(obstacles)
        parts = [_parts(obstacle) for obstacle in self.source]
        count = len(parts)
        widths = {"verts": 2, "e0": 2, "e1": 2, "discs": 3, "sides": 4, "rounded": 6}
        self.offsets: dict[str, np.ndarray] = {}
        for base in _BASES:
            arrays = [getattr(p, base) for p in parts]
            setattr(self, base, np.concatenate(arrays) if arrays else np.zeros((0, widths[base])))
            self.offsets[base] = np.concatenate([[0], np.cumsum([len(a) for a in arrays])])
        self.radius = np.array([p.radius for p in parts])
        self.boxes = np.array([p.box for p in parts]) if count else np.zeros((0, 4))
        v_counts = np.diff(self.offsets["verts"]).astype(np.intp)
        e_counts = np.diff(self.offsets["e0"]).astype(np.intp)
        closed = np.array([p.closed for p in parts], dtype=bool)
        ids = np.arange(count)
        self.e_poly = np.repeat(closed, e_counts)
        # Candidates [vertex..., edge...] regrouped by owner so reduceat can take
        # per-obstacle minima; every obstacle has at least one vertex, so no group is empty.
        owners = np.concatenate([np.repeat(ids, v_counts), np.repeat(ids, e_counts)])
        self.perm = np.argsort(owners, kind="stable")
        self.group_start = np.concatenate([[0], np.cumsum(v_counts + e_counts)[:-1]]).astype(
            np.intp
        ) if count else np.zeros(0, np.intp)
        # Solid polygons' edges, grouped per polygon, for even-odd containment.
        self.poly_edges = np.flatnonzero(self.e_poly)
        self.poly_ids = np.flatnonzero(closed)
        poly_counts = e_counts[closed]
        self.poly_start = np.concatenate([[0], np.cumsum(poly_counts)[:-1]]).astype(np.intp) \
            if len(poly_counts) else np.zeros(0, np.intp)
        self._derive()

    def _derive(self) -> None:
        """The component arrays the kernels read, from the base arrays."""
        # Components apart: elementwise arithmetic on tiny arrays beats einsum here.
        self.vx, self.vy = self.verts[:, 0].copy(), self.verts[:, 1].copy()
        self.e0x, self.e0y = self.e0[:, 0].copy(), self.e0[:, 1].copy()
        self.edx, self.edy = self.e1[:, 0] - self.e0x, self.e1[:, 1] - self.e0y
        self.e_inv = 1.0 / (self.edx**2 + self.edy**2) if len(self.e0) else np.zeros(0)
        self.poly_e0, self.poly_e1 = self.e0[self.poly_edges], self.e1[self.poly_edges]
        self.disc_x, self.disc_y, self.disc_r = self.discs.T
        self.side_x, self.side_y, self.side_dx, self.side_dy = self.sides.T
        self.seg_x, self.seg_y, self.seg_dx, self.seg_dy, self.seg_r = self.rounded[:, :5].T
        self.seg_is_circle = self.rounded[:, 5] > 0.5
        denom = self.seg_dx**2 + self.seg_dy**2
        self.seg_inv = np.where(denom > 0, 1.0 / np.where(denom > 0, denom, 1.0), 0.0)

    def replaced(self, index: int, obstacle: Obstacle) -> PackedWorld | None:
        """A copy with obstacle ``index`` swapped, or None if its layout differs."""
        old, new = _parts(self.source[index]), _parts(obstacle)
        if old.closed != new.closed or any(
            getattr(old, base).shape != getattr(new, base).shape for base in _BASES
        ):
            return None
        # Copy on write: a node on another thread may still be reading this pack.
        patched = copy.copy(self)
        patched.source = (*self.source[:index], obstacle, *self.source[index + 1 :])
        for base in _BASES:
            lo, hi = self.offsets[base][index], self.offsets[base][index + 1]
            array = getattr(self, base).copy()
            array[lo:hi] = getattr(new, base)
            setattr(patched, base, array)
        patched.radius = self.radius.copy()
        patched.radius[index] = new.radius
        patched.boxes = self.boxes.copy()
        patched.boxes[index] = new.box
        patched._derive()
        return patched

    def is_current(self, obstacles: Sequence[Obstacle]) -> bool:
        # Obstacles are frozen, so any change replaces a list element: identity suffices.
        # Not strict: another thread (a fault injector) may append while we compare;
        # the next call then sees the new length.
        return len(obstacles) == len(self.source) and all(
            a is b for a, b in zip(obstacles, self.source, strict=False)
        )


def crossing_parity(points: np.ndarray, e0: np.ndarray, e1: np.ndarray) -> np.ndarray:
    """Per (point, edge): does a +x ray from the point cross the edge? (M, E) bool."""
    px, py = points[:, None, 0], points[:, None, 1]
    y0, y1 = e0[None, :, 1], e1[None, :, 1]
    straddle = (y0 > py) != (y1 > py)
    dy = np.where(straddle, y1 - y0, 1.0)
    x_at = e0[None, :, 0] + (py - y0) * (e1[None, :, 0] - e0[None, :, 0]) / dy
    return straddle & (px < x_at)


class World:
    """The obstacles around the chair; mutable mid-run (pop-ups, walking people).

    ``obstacles`` is a plain list: ``add``/``move``/``remove`` are the intended
    edits, but replacing elements directly works too (obstacles are immutable,
    so the vectorised cache notices any replacement).
    """

    def __init__(self, obstacles: Sequence[Obstacle] = ()) -> None:
        self.obstacles: list[Obstacle] = []
        for k, obstacle in enumerate(obstacles):
            try:
                self.add(obstacle)
            except TypeError as err:
                raise TypeError(f"obstacles[{k}]: {err}") from None
        self._packed: PackedWorld | None = None

    def add(self, obstacle: Obstacle) -> int:
        """Add an obstacle; returns its index."""
        core_of(obstacle)  # rejects anything that is not an obstacle, naming it
        self.obstacles.append(obstacle)
        return len(self.obstacles) - 1

    def move(self, index: int, obstacle: Obstacle) -> None:
        """Replace obstacle ``index`` (a moved or reshaped obstacle)."""
        self._check_index(index)
        core_of(obstacle)
        pack = self._packed
        if pack is not None and pack.is_current(self.obstacles):
            self._packed = pack.replaced(index, obstacle)
        self.obstacles[index] = obstacle

    def remove(self, index: int) -> Obstacle:
        """Remove obstacle ``index`` like ``list.pop``: later indices shift down by one."""
        self._check_index(index)
        return self.obstacles.pop(index)

    def _check_index(self, index: int) -> None:
        if not 0 <= index < len(self.obstacles):
            raise IndexError(
                f"obstacle index {index} out of range: the world has {len(self.obstacles)}"
            )

    def packed(self) -> PackedWorld:
        """The obstacles as arrays, rebuilt only after a change."""
        if self._packed is None or not self._packed.is_current(self.obstacles):
            self._packed = PackedWorld(self.obstacles)
        return self._packed

    def distances(self, outline: np.ndarray) -> np.ndarray:
        """Signed distance from the convex outline to every obstacle, shape (len(obstacles),)."""
        return self._screen(_check_outline(outline))[0]

    def _screen(self, outline: np.ndarray, depths: bool = True):
        """Per-obstacle signed distances by vectorised vertex/edge tests.

        Apart, the gap between two polygonal cores is attained at a vertex of
        one and an edge of the other, so (obstacle vertices x outline edges) and
        (outline corners x obstacle edges) cover it; overlaps are found by edge
        crossings and containment, and only those go to the exact path.
        """
        pack = self.packed()
        count = len(pack.source)
        if count == 0:
            return np.zeros(0), None
        ox, oy = outline[:, 0], outline[:, 1]
        nxt = _next_index(len(outline))
        adx, ady = ox[nxt] - ox, oy[nxt] - oy
        area2 = float(np.dot(ox, oy[nxt]) - np.dot(ox[nxt], oy))
        turns = adx * ady[nxt] - ady * adx[nxt]
        if not (np.all(turns >= -1e-12) or np.all(turns <= 1e-12)):
            raise ValueError("outline must be convex (the chair is a rectangle: chair_outline())")
        a_inv = 1.0 / (adx**2 + ady**2)
        # Obstacle vertices (rows) against the outline's edges (columns).
        rx = pack.vx[:, None] - ox[None]
        ry = pack.vy[:, None] - oy[None]
        tv = np.clip((rx * adx + ry * ady) * a_inv, 0.0, 1.0)
        d2v = (rx - tv * adx) ** 2 + (ry - tv * ady) ** 2
        vert_edge = np.argmin(d2v, axis=1)
        d_vert = np.sqrt(d2v[np.arange(len(d2v)), vert_edge])
        turn = adx * ry - ady * rx
        inside = np.all(turn >= 0, axis=1) if area2 > 0 else np.all(turn <= 0, axis=1)
        d_vert = np.where(inside, -1.0, d_vert)  # flag: this core reaches into the chair
        if len(pack.e0x):
            # Outline corners (rows) against the obstacles' edges (columns).
            qx = ox[:, None] - pack.e0x[None]
            qy = oy[:, None] - pack.e0y[None]
            te = np.clip((qx * pack.edx + qy * pack.edy) * pack.e_inv, 0.0, 1.0)
            d2e = (qx - te * pack.edx) ** 2 + (qy - te * pack.edy) ** 2
            edge_corner = np.argmin(d2e, axis=0)
            d_edge = np.sqrt(d2e[edge_corner, np.arange(d2e.shape[1])])
            # Proper crossings of outline edge i (corner i -> i+1) with obstacle edges.
            side = pack.edx * qy - pack.edy * qx  # which side of each obstacle edge each corner is
            s_start = adx[:, None] * (pack.e0y[None] - oy[:, None]) - ady[:, None] * (
                pack.e0x[None] - ox[:, None]
            )
            e1x, e1y = pack.e0x + pack.edx, pack.e0y + pack.edy
            s_end = adx[:, None] * (e1y[None] - oy[:, None]) - ady[:, None] * (
                e1x[None] - ox[:, None]
            )
            crossed = ((side * side[nxt]) < 0) & ((s_start * s_end) < 0)
            d_edge = np.where(crossed.any(axis=0), -1.0, d_edge)
        else:
            d_edge = np.zeros(0)
            te = edge_corner = None
        cand = np.concatenate([d_vert, d_edge])[pack.perm]
        d_core = np.minimum.reduceat(cand, pack.group_start)
        overlap = d_core < 0.0
        if len(pack.poly_edges):
            # The chair wholly inside a solid polygon crosses nothing: test one corner.
            py = oy[0]
            y0 = pack.e0y[pack.poly_edges]
            y1 = y0 + pack.edy[pack.poly_edges]
            straddle = (y0 > py) != (y1 > py)
            dy = np.where(straddle, pack.edy[pack.poly_edges], 1.0)
            x_at = pack.e0x[pack.poly_edges] + (py - y0) * pack.edx[pack.poly_edges] / dy
            hit = (straddle & (ox[0] < x_at)).astype(np.intp)
            odd = np.add.reduceat(hit, pack.poly_start) % 2 == 1
            overlap[pack.poly_ids[odd]] = True
        signed = d_core - pack.radius
        exact: dict[int, Contact] = {}
        if depths:
            for k in np.flatnonzero(overlap):
                # The core overlaps the outline: the depth needs the exact (slower) path.
                exact[int(k)] = obstacle_contact(outline, pack.source[k], int(k))
                signed[k] = exact[int(k)].distance
        else:
            signed[overlap] = -np.inf  # only the sign is wanted (collides)
        return signed, (exact, cand, vert_edge, tv, edge_corner, te)

    def clearance(self, outline: np.ndarray) -> Contact | None:
        """The obstacle nearest the outline with the exact points; None for an empty world."""
        outline = _check_outline(outline)
        signed, screen = self._screen(outline)
        if len(signed) == 0:
            return None
        k = int(np.argmin(signed))
        exact, cand, vert_edge, tv, edge_corner, te = screen
        if k in exact:
            return exact[k]
        pack = self.packed()
        # Apart: rebuild the closest pair from the winning vertex-edge candidate.
        lo = pack.group_start[k]
        hi = pack.group_start[k + 1] if k + 1 < len(pack.group_start) else len(cand)
        which = int(pack.perm[lo + int(np.argmin(cand[lo:hi]))])
        nv = len(pack.vx)
        if which < nv:
            j = int(vert_edge[which])
            t = float(tv[which, j])
            core = pack.verts[which]
            chair = outline[j] + t * (outline[(j + 1) % len(outline)] - outline[j])
        else:
            e = which - nv
            i = int(edge_corner[e])
            t = float(te[i, e])
            chair = outline[i]
            core = pack.e0[e] + t * (pack.e1[e] - pack.e0[e])
        gap = chair - core
        length = float(np.hypot(gap[0], gap[1]))
        if length > 1e-9:
            normal = gap / length
            point_obstacle = core + pack.radius[k] * normal
            return Contact(
                obstacle_index=k,
                distance=float(signed[k]),
                point_chair=(float(chair[0]), float(chair[1])),
                point_obstacle=(float(point_obstacle[0]), float(point_obstacle[1])),
                normal=(float(normal[0]), float(normal[1])),
            )
        # Cores touching (no direction from a zero gap): the exact path.
        return obstacle_contact(outline, pack.source[k], k)

    def collides(self, outline: np.ndarray) -> bool:
        """True if the outline touches or overlaps any obstacle."""
        signed = self._screen(_check_outline(outline), depths=False)[0]
        return bool(len(signed) and signed.min() <= 0.0)

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) around every obstacle; (0, 0, 0, 0) for an empty world."""
        pack = self.packed()
        if len(pack.source) == 0:
            return (0.0, 0.0, 0.0, 0.0)
        lo, hi = pack.boxes[:, :2].min(axis=0), pack.boxes[:, 2:].max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
