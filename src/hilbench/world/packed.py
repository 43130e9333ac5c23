"""All obstacles flattened into numpy arrays for the vectorised kernels."""

from __future__ import annotations

import copy
import functools
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hilbench.world.shapes import Circle, Obstacle, core_of, next_index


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
        e0, e1 = core, core[next_index(len(core))]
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
        ids = np.arange(count)
        # Which obstacle each row belongs to (the sonar reports its source).
        self.disc_owner = np.repeat(ids, np.diff(self.offsets["discs"]).astype(np.intp))
        self.side_owner = np.repeat(ids, np.diff(self.offsets["sides"]).astype(np.intp))
        self.seg_owner = np.repeat(ids, np.diff(self.offsets["rounded"]).astype(np.intp))
        self.radius = np.array([p.radius for p in parts])
        self.boxes = np.array([p.box for p in parts]) if count else np.zeros((0, 4))
        v_counts = np.diff(self.offsets["verts"]).astype(np.intp)
        e_counts = np.diff(self.offsets["e0"]).astype(np.intp)
        closed = np.array([p.closed for p in parts], dtype=bool)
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
        self._kernel_layout = None  # the C kernels' layout (kernel.py): kept by replaced()
        self._derive()

    def _derive(self) -> None:
        """The component arrays the kernels read, from the base arrays."""
        # Components apart: elementwise arithmetic on tiny arrays beats einsum here.
        self.vx, self.vy = self.verts[:, 0].copy(), self.verts[:, 1].copy()
        self.e0x, self.e0y = self.e0[:, 0].copy(), self.e0[:, 1].copy()
        self.edx, self.edy = self.e1[:, 0] - self.e0x, self.e1[:, 1] - self.e0y
        self.e_inv = 1.0 / (self.edx**2 + self.edy**2) if len(self.e0) else np.zeros(0)
        # The edge ends as the clearance kernel's crossing test computes them (e0 + delta,
        # which need not equal e1 bit for bit), and row indices: made once, not per call.
        self.e_endx, self.e_endy = self.e0x + self.edx, self.e0y + self.edy
        self.vert_rows = np.arange(len(self.vx))
        self.edge_cols = np.arange(len(self.e0x))
        self.poly_e0, self.poly_e1 = self.e0[self.poly_edges], self.e1[self.poly_edges]
        self.disc_x, self.disc_y, self.disc_r = self.discs.T
        self.side_x, self.side_y, self.side_dx, self.side_dy = self.sides.T
        self.seg_x, self.seg_y, self.seg_dx, self.seg_dy, self.seg_r = self.rounded[:, :5].T
        self.seg_is_circle = self.rounded[:, 5] > 0.5
        denom = self.seg_dx**2 + self.seg_dy**2
        self.seg_inv = np.where(denom > 0, 1.0 / np.where(denom > 0, denom, 1.0), 0.0)
        self._kernel_view = None  # the C kernels' view (kernel.world_view), made on first use

    def __getstate__(self) -> dict:
        # The kernel's view holds raw addresses (ctypes refuses to pickle those, and
        # they would be meaningless elsewhere): a copy or an unpickled pack makes its own.
        state = self.__dict__.copy()
        state["_kernel_view"] = state["_kernel_layout"] = None
        return state

    def replaced(self, index: int, obstacle: Obstacle) -> PackedWorld | None:
        """A copy with obstacle ``index`` swapped, or None if its layout differs."""
        old, new = _parts(self.source[index]), _parts(obstacle)
        if old.closed != new.closed or any(
            getattr(old, base).shape != getattr(new, base).shape for base in _BASES
        ):
            return None
        # Copy on write: a node on another thread may still be reading this pack.
        patched = copy.copy(self)
        patched._kernel_layout = self._kernel_layout  # same layout (copy drops kernel state)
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
            map(operator.is_, obstacles, self.source)  # map: no generator frame per element
        )


def crossing_parity(points: np.ndarray, e0: np.ndarray, e1: np.ndarray) -> np.ndarray:
    """Per (point, edge): does a +x ray from the point cross the edge? (M, E) bool."""
    px, py = points[:, None, 0], points[:, None, 1]
    y0, y1 = e0[None, :, 1], e1[None, :, 1]
    straddle = (y0 > py) != (y1 > py)
    dy = np.where(straddle, y1 - y0, 1.0)
    x_at = e0[None, :, 0] + (py - y0) * (e1[None, :, 0] - e0[None, :, 0]) / dy
    return straddle & (px < x_at)
