"""Exact nearest points between the chair's convex outline and one obstacle.

Signed distance: the gap when apart; when they overlap, minus the
penetration depth, the length of the shortest translation of the chair that
separates them. Both come from the Minkowski difference of the outline and
the obstacle's core (exact for circles, walls and convex polygons). A
non-convex polygon is split into convex pieces (ear clipping, then
Hertel-Mehlhorn merging): its gap is the least gap to a piece, and its depth
the distance to the boundary of the union of the pieces' Minkowski
differences, so it is exact too and the contact points lie on the polygon's
real edges, never on a diagonal.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hilbench.world.shapes import (
    EPS,
    Obstacle,
    ccw,
    core_of,
    ear_clip,
    is_convex,
    merge_convex,
    next_index,
)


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


@functools.lru_cache(maxsize=4096)
def convex_pieces(obstacle: Obstacle) -> tuple[np.ndarray, ...]:
    """Convex CCW pieces whose union is the obstacle's core (one unless a non-convex polygon)."""
    core, closed, _ = core_of(obstacle)
    if closed and not is_convex(core):
        return tuple(core[piece] for piece in merge_convex(core, ear_clip(core)))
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
    a_edges = a[a_order[next_index(n)]] - a[a_order]
    c_edges = c[c_order[next_index(m)]] - c[c_order]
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
    start, end = hull, hull[next_index(len(hull))]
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


def check_outline(outline: np.ndarray) -> np.ndarray:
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
    delta = np.concatenate([d[0][next_index(len(d[0]))] - d[0] for d in diffs])
    owner = np.repeat(np.arange(len(diffs)), counts)
    # Every piece's half-planes, padded to kmax with copies of its first one.
    normals = np.zeros((len(diffs), kmax, 2))
    anchors = np.zeros((len(diffs), kmax, 2))
    for p, (verts, _, _) in enumerate(diffs):
        edge = verts[next_index(len(verts))] - verts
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
    outline = ccw(check_outline(outline))
    if not is_convex(outline):
        raise ValueError("outline must be convex (the chair is a rectangle: chair_outline())")
    _, _, radius = core_of(obstacle)
    best = None
    pieces = convex_pieces(obstacle)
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
