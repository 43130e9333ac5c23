"""The world: obstacles, the chair's outline, clearance and collisions.

See docs/design.md#physics-and-geometry.

World frame: metres, x and y in the floor plane, headings counter-clockwise
from +x, radians. The shapes live in ``shapes`` (a ``Segment``'s thickness
makes it a capsule; a ``Polygon`` is solid), the exact per-obstacle distance
in ``contact``; ``World`` screens all obstacles at once with the arrays of
``packed`` and takes the exact path only for the nearest one and for those
that overlap the chair. This module re-exports the names the bench uses.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence

import numpy as np

from hilbench.world import kernel
from hilbench.world.contact import Contact, check_outline, obstacle_contact
from hilbench.world.packed import PackedWorld, crossing_parity
from hilbench.world.ring import CHAIR_LENGTH_M, CHAIR_WIDTH_M
from hilbench.world.shapes import Circle, Obstacle, Polygon, Segment, core_of, next_index

__all__ = [
    "Circle",
    "Contact",
    "Obstacle",
    "PackedWorld",
    "Polygon",
    "Segment",
    "World",
    "chair_outline",
    "crossing_parity",
    "obstacle_contact",
]


def chair_outline(
    x: float,
    y: float,
    heading: float,
    length: float = CHAIR_LENGTH_M,
    width: float = CHAIR_WIDTH_M,
) -> np.ndarray:
    """The chair's rectangular outline: (4, 2) corners counter-clockwise, centred at (x, y).

    Order: front-right, front-left, rear-left, rear-right. Each corner is the body corner
    (px, py) rotated by the heading, ``fma(py, -sin, px * cos) + x`` and
    ``fma(py, cos, px * sin) + y`` (the C kernel's ``hw_chair_outline``: one rounding for
    the second product and the sum, as numpy's matmul gives on this machine).
    """
    _check_chair(length, width)
    corners = kernel.CHAIR_OUTLINE()
    kernel.library().hw_chair_outline(x, y, heading, length, width, ctypes.addressof(corners))
    return np.frombuffer(corners).reshape(4, 2)


def _check_chair(length: float, width: float) -> None:
    if not (length > 0.0 and width > 0.0):
        raise ValueError(f"chair length and width must be > 0 m, got {length} x {width}")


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
        outline = check_outline(outline)
        pack = self.packed()  # once: another thread may edit the world meanwhile
        if not pack.source:
            return np.zeros(0)
        if len(outline) > kernel.HW_MAX_CORNERS:
            return self.reference_distances(outline)
        return self._kernel_signed(outline, pack)[0]

    def reference_distances(self, outline: np.ndarray) -> np.ndarray:
        """``distances`` by the numpy reference implementation (the C kernel's oracle)."""
        return self._screen(check_outline(outline))[0]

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
        nxt = next_index(len(outline))
        adx, ady = ox[nxt] - ox, oy[nxt] - oy
        area2 = float(np.dot(ox, oy[nxt]) - np.dot(ox[nxt], oy))
        turns = adx * ady[nxt] - ady * adx[nxt]
        if not ((turns >= -1e-12).all() or (turns <= 1e-12).all()):
            raise ValueError("outline must be convex (the chair is a rectangle: chair_outline())")
        a_inv = 1.0 / (adx**2 + ady**2)
        # Obstacle vertices (rows) against the outline's edges (columns).
        rx = pack.vx[:, None] - ox[None]
        ry = pack.vy[:, None] - oy[None]
        tv = np.clip((rx * adx + ry * ady) * a_inv, 0.0, 1.0)
        d2v = (rx - tv * adx) ** 2 + (ry - tv * ady) ** 2
        vert_edge = np.argmin(d2v, axis=1)
        d_vert = np.sqrt(d2v[pack.vert_rows, vert_edge])
        turn = adx * ry - ady * rx
        inside = (turn >= 0).all(axis=1) if area2 > 0 else (turn <= 0).all(axis=1)
        d_vert = np.where(inside, -1.0, d_vert)  # flag: this core reaches into the chair
        if len(pack.e0x):
            # Outline corners (rows) against the obstacles' edges (columns).
            qx = ox[:, None] - pack.e0x[None]
            qy = oy[:, None] - pack.e0y[None]
            te = np.clip((qx * pack.edx + qy * pack.edy) * pack.e_inv, 0.0, 1.0)
            d2e = (qx - te * pack.edx) ** 2 + (qy - te * pack.edy) ** 2
            edge_corner = np.argmin(d2e, axis=0)
            d_edge = np.sqrt(d2e[edge_corner, pack.edge_cols])
            # Proper crossings of outline edge i (corner i -> i+1) with obstacle edges.
            side = pack.edx * qy - pack.edy * qx  # which side of each obstacle edge each corner is
            s_start = adx[:, None] * (pack.e0y[None] - oy[:, None]) - ady[:, None] * (
                pack.e0x[None] - ox[:, None]
            )
            e1x, e1y = pack.e_endx, pack.e_endy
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

    def _kernel_screen(self, outline: np.ndarray, pack: PackedWorld) -> tuple:
        """One C screen of every obstacle: (overlap count, rows, flags, nearest, contact, outline).

        ``rows`` holds per obstacle the screened signed distance (-inf where the
        core overlaps, ``flags`` set) and its closest candidate (worldkernel.h);
        ``contact`` the nearest one's closest pair when nothing overlaps.
        """
        view = kernel.world_view(pack)
        rows, flags = view.rows_type(), view.flags_type()
        best, contact = ctypes.c_int64(), view.contact_type()
        outline = np.ascontiguousarray(outline)
        got = kernel.library().hw_clearance(
            view.address, outline.ctypes.data, len(outline), ctypes.addressof(rows),
            ctypes.addressof(flags), ctypes.addressof(best), ctypes.addressof(contact),
        )
        if got < 0:
            _kernel_error(got)
        return got, rows, flags, best.value, contact, outline

    def _kernel_signed(
        self, outline: np.ndarray, pack: PackedWorld, screen: tuple | None = None
    ) -> tuple[np.ndarray, int, dict[int, Contact], tuple]:
        """Signed distances by the kernel, the overlaps' depths (and contacts) exact."""
        if screen is None:
            screen = self._kernel_screen(outline, pack)
        got, rows, flags = screen[:3]
        count = len(pack.source)
        signed = np.frombuffer(rows)[kernel.HW_SIGNED :: kernel.HW_ROW][:count].copy()
        exact: dict[int, Contact] = {}
        if got:
            for k in np.flatnonzero(np.frombuffer(flags, dtype=np.int8)[:count]):
                # The core overlaps the outline: the depth needs the exact (slower) path.
                exact[int(k)] = obstacle_contact(outline, pack.source[k], int(k))
                signed[k] = exact[int(k)].distance
        return signed, screen[3], exact, screen

    def clearance(self, outline: np.ndarray) -> Contact | None:
        """The obstacle nearest the outline with the exact points; None for an empty world."""
        outline = _outline_shape(outline)
        pack = self.packed()
        if not pack.source:
            return None
        if len(outline) > kernel.HW_MAX_CORNERS:
            return self.reference_clearance(outline)  # checks finiteness itself
        return self._screened_contact(self._kernel_screen(outline, pack), pack)

    def chair_clearance(
        self, x: float, y: float, heading: float, length: float = CHAIR_LENGTH_M,
        width: float = CHAIR_WIDTH_M,
    ) -> tuple[np.ndarray, Contact | None]:
        """``(outline, clearance(outline))`` of the chair at this pose, in one kernel call
        (the world node's check every tick: no numpy on the way unless something overlaps)."""
        pack = self.packed()
        if not pack.source:
            return chair_outline(x, y, heading, length, width), None
        _check_chair(length, width)
        corners = kernel.CHAIR_OUTLINE()
        view = kernel.world_view(pack)
        rows, flags = view.rows_type(), view.flags_type()
        best, contact = ctypes.c_int64(), view.contact_type()
        got = kernel.library().hw_chair_clearance(
            view.address, x, y, heading, length, width, ctypes.addressof(corners),
            ctypes.addressof(rows), ctypes.addressof(flags), ctypes.addressof(best),
            ctypes.addressof(contact),
        )
        outline = np.frombuffer(corners).reshape(4, 2)
        if got < 0:
            _kernel_error(got)
        return outline, self._screened_contact((got, rows, flags, best.value, contact, outline),
                                               pack)

    def _screened_contact(self, screen: tuple, pack: PackedWorld) -> Contact:
        """The nearest obstacle's Contact from a kernel screen (``_kernel_screen``'s tuple)."""
        got, rows, _, k, contact, outline = screen
        if got:
            # Overlaps: their depths take the exact (slower) path, then the least wins.
            signed, _, exact, _ = self._kernel_signed(outline, pack, screen)
            k = int(np.argmin(signed))
            if k in exact:
                return exact[k]
            contact = kernel.view_contact(pack, outline, rows, k)
        if contact[kernel.HW_CONTACT_OK]:
            return Contact(
                obstacle_index=k,
                distance=rows[kernel.HW_ROW * k + kernel.HW_SIGNED],
                point_chair=(contact[0], contact[1]),
                point_obstacle=(contact[2], contact[3]),
                normal=(contact[4], contact[5]),
            )
        # Cores touching (no direction from a zero gap): the exact path.
        return obstacle_contact(outline, pack.source[k], k)

    def reference_clearance(self, outline: np.ndarray) -> Contact | None:
        """``clearance`` by the numpy reference implementation (the C kernel's oracle)."""
        outline = check_outline(outline)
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
        outline = check_outline(outline)
        pack = self.packed()
        if not pack.source:
            return False
        if len(outline) > kernel.HW_MAX_CORNERS:
            return self.reference_collides(outline)
        got, rows, _, k, _, _ = self._kernel_screen(outline, pack)
        return bool(got) or rows[kernel.HW_ROW * k + kernel.HW_SIGNED] <= 0.0

    def reference_collides(self, outline: np.ndarray) -> bool:
        """``collides`` by the numpy reference implementation (the C kernel's oracle)."""
        signed = self._screen(check_outline(outline), depths=False)[0]
        return bool(len(signed) and signed.min() <= 0.0)

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) around every obstacle; (0, 0, 0, 0) for an empty world."""
        pack = self.packed()
        if len(pack.source) == 0:
            return (0.0, 0.0, 0.0, 0.0)
        lo, hi = pack.boxes[:, :2].min(axis=0), pack.boxes[:, 2:].max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _outline_shape(outline: np.ndarray) -> np.ndarray:
    """check_outline without the finiteness test, which the kernel makes (saves a numpy call)."""
    outline = np.asarray(outline, dtype=float)
    if outline.ndim != 2 or outline.shape[1] != 2 or outline.shape[0] < 3:
        return check_outline(outline)  # raises, naming the shape
    return outline


def _kernel_error(code: int) -> None:
    """Raise what check_outline and the reference screen raise for this kernel error."""
    if code == kernel.HW_ERR_FINITE:
        raise ValueError("outline has non-finite corners (NaN or inf in the chair pose?)")
    if code == kernel.HW_ERR_CONVEX:
        raise ValueError("outline must be convex (the chair is a rectangle: chair_outline())")
    raise ValueError(f"outline rejected by the world kernel (code {code})")
