"""The ultrasonic ring's readings against the world.

See docs/contracts/ultrasonic-mavlink.md and docs/design.md#physics-and-geometry.

A reading is the distance from the sensor's mounting point to the nearest
obstacle surface inside its beam cone (a planar sector of the sensor's
``fov``), clipped to [min_range, max_range], ``inf`` when nothing is within
max_range. The chair's own body is ignored.

The default ``method="exact"`` needs no fan of rays. Every obstacle is a
union of *rounded segments* (a circle is a zero-length one; a wall a
capsule; a polygon its edges), each convex. For a convex set S and a
convex cone C with apex s outside S, the nearest point of S inside C is
either S's unconstrained nearest point to s (if that lies in C) or the
first hit of one of C's two edge rays (otherwise the minimum lies on the
cone's boundary, and along a ray from the apex the first entry is nearest).
So the reading is the minimum over primitives of those three candidates,
which also means a thin post inside the cone is never missed. An apex
inside an obstacle reads 0 (then min_range).

``method="rays"`` is the classic alternative kept for comparison: a fan of
``rays_per_beam`` rays evenly across the cone plus, so that a thin post
between two rays is not missed, the exact nearest point of every circle
whose nearest point lies in the cone. It misses wall corners and polygon
vertices between rays, so it reads too far, never too near.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence

import numpy as np

from hilbench.world import kernel
from hilbench.world.geometry import World
from hilbench.world.packed import PackedWorld, crossing_parity
from hilbench.world.ring import MAX_RANGE_M, MIN_RANGE_M, SensorSpec, default_ring

_METHODS = ("exact", "rays")


def _ray_hits(
    ox: np.ndarray, oy: np.ndarray, ux: np.ndarray, uy: np.ndarray, pack: PackedWorld
) -> tuple[np.ndarray, np.ndarray]:
    """Distance along each ray (origins ox, oy; unit directions ux, uy) to the first
    surface, and that surface's obstacle index (-1 for a miss)."""
    candidates = [np.full((len(ox), 1), np.inf)]
    owners = [np.full(1, -1, dtype=np.intp)]
    if len(pack.disc_x):
        wx = ox[:, None] - pack.disc_x[None]
        wy = oy[:, None] - pack.disc_y[None]
        b = wx * ux[:, None] + wy * uy[:, None]
        disc = b * b - (wx * wx + wy * wy - pack.disc_r[None] ** 2)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        candidates.append(np.where((disc >= 0) & (t >= 0), t, np.inf))
        owners.append(pack.disc_owner)
    if len(pack.side_x):
        ex, ey = pack.side_dx[None], pack.side_dy[None]
        den = ux[:, None] * ey - uy[:, None] * ex
        parallel = np.abs(den) <= 1e-15
        den = np.where(parallel, 1.0, den)
        wx = pack.side_x[None] - ox[:, None]
        wy = pack.side_y[None] - oy[:, None]
        t = (wx * ey - wy * ex) / den
        lam = (wx * uy[:, None] - wy * ux[:, None]) / den
        ok = ~parallel & (t >= 0) & (lam >= 0) & (lam <= 1)
        candidates.append(np.where(ok, t, np.inf))
        owners.append(pack.side_owner)
    t_all = np.concatenate(candidates, axis=1)
    first = np.argmin(t_all, axis=1)
    return t_all[np.arange(len(ox)), first], np.concatenate(owners)[first]


def _check_pose(x: float, y: float, heading: float) -> None:
    for field, value in (("x", x), ("y", y), ("heading", heading)):
        if not math.isfinite(value):
            raise ValueError(f"scan: chair pose {field} must be finite, got {value}")


class SonarRing:
    """The ring of ultrasonic sensors read against a World with numpy.

    ``method="exact"`` (default) gives the exact nearest surface in each cone
    and ignores ``rays_per_beam``; ``method="rays"`` casts ``rays_per_beam``
    rays per cone (see the module doc).
    """

    def __init__(
        self,
        ring: Sequence[SensorSpec] | None = None,
        min_range: float = MIN_RANGE_M,
        max_range: float = MAX_RANGE_M,
        rays_per_beam: int = 9,
        method: str = "exact",
    ) -> None:
        self.ring: list[SensorSpec] = list(default_ring() if ring is None else ring)
        if not self.ring:
            raise ValueError(
                "ring is empty: give at least one SensorSpec (or None for the default)"
            )
        if not (0.0 <= min_range < max_range and math.isfinite(max_range)):
            raise ValueError(
                f"need 0 <= min_range < max_range < inf, got min_range={min_range}, "
                f"max_range={max_range}"
            )
        if method not in _METHODS:
            raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
        if method == "rays" and rays_per_beam < 1:
            raise ValueError(f"rays_per_beam must be >= 1, got {rays_per_beam}")
        for spec in self.ring:
            if not 0.0 < spec.fov < math.pi:
                raise ValueError(
                    f"sensor {spec.index}: fov must be in (0, pi) rad, got {spec.fov}"
                )
        self.min_range = float(min_range)
        self.max_range = float(max_range)
        self.rays_per_beam = int(rays_per_beam)
        self.method = method
        self._mount = np.array([[s.x, s.y] for s in self.ring], dtype=float)
        self._bearing = np.array([s.bearing for s in self.ring], dtype=float)
        self._half = 0.5 * np.array([s.fov for s in self.ring], dtype=float)
        self._cos_half = np.cos(self._half)
        if method == "rays":
            spread = np.linspace(-1.0, 1.0, self.rays_per_beam) if self.rays_per_beam > 1 else (
                np.zeros(1)
            )
            self._ray_offsets = spread[None, :] * self._half[:, None]  # (N, K)
        else:
            self._ray_offsets = np.stack([-self._half, self._half], axis=1)  # the cone's edges
        self._kernel = kernel.RingView(
            self._mount, self._bearing, self._cos_half, self._ray_offsets,
            method == "rays", self.min_range, self.max_range,
        )

    def poses(self, x: float, y: float, heading: float) -> tuple[np.ndarray, np.ndarray]:
        """World-frame sensor mounting points (N, 2) and beam bearings (N,) for a chair pose."""
        c, s = math.cos(heading), math.sin(heading)
        mx, my = self._mount[:, 0], self._mount[:, 1]
        apex = np.stack([x + c * mx - s * my, y + s * mx + c * my], axis=1)
        return apex, self._bearing + heading

    def scan(self, world: World, x: float, y: float, heading: float) -> np.ndarray:
        """Readings (N,) in metres for the chair at (x, y, heading); inf where nothing in range."""
        return self.scan_with_sources(world, x, y, heading)[0]

    def scan_with_sources(
        self, world: World, x: float, y: float, heading: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Readings (N,) as ``scan``, and the index of the obstacle each sensor sees (-1: none)."""
        _check_pose(x, y, heading)
        view, ring = kernel.world_view(world.packed()), self._kernel
        readings, sources = ring.readings_type(), ring.sources_type()
        kernel.library().hw_scan(view.address, ring.address, x, y, heading,
                                 ctypes.addressof(readings), ctypes.addressof(sources))
        return np.frombuffer(readings), np.frombuffer(sources, dtype=np.int64)

    def reference_scan_with_sources(
        self, world: World, x: float, y: float, heading: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """``scan_with_sources`` by the numpy reference implementation (the C kernel's oracle)."""
        _check_pose(x, y, heading)
        apex, bearing = self.poses(x, y, heading)
        nearest, source = self._nearest(world, apex, bearing)
        out = np.clip(nearest, self.min_range, self.max_range)
        far = nearest > self.max_range
        out[far] = np.inf
        source[far] = -1
        return out, source

    def _nearest(
        self, world: World, apex: np.ndarray, bearing: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        pack = world.packed()
        n = len(apex)
        if len(pack.seg_x) == 0:
            return np.full(n, np.inf), np.full(n, -1, dtype=np.intp)
        ax, ay = apex[:, 0:1], apex[:, 1:2]
        bx, by = np.cos(bearing)[:, None], np.sin(bearing)[:, None]
        # Each primitive's nearest point to each apex: a point of its core segment, minus r.
        rx, ry = ax - pack.seg_x[None], ay - pack.seg_y[None]
        t = np.clip((rx * pack.seg_dx + ry * pack.seg_dy) * pack.seg_inv, 0.0, 1.0)
        cx = t * pack.seg_dx - rx  # apex -> nearest core point
        cy = t * pack.seg_dy - ry
        core_dist = np.sqrt(cx * cx + cy * cy)
        surface = core_dist - pack.seg_r[None]
        inside = surface <= 0.0
        in_cone = cx * bx + cy * by >= core_dist * self._cos_half[:, None] - 1e-12
        if self.method == "rays":
            in_cone &= pack.seg_is_circle[None]  # only circles get the exact nearest point
        point = np.where(in_cone | inside, np.maximum(surface, 0.0), np.inf)
        nearest_point = np.argmin(point, axis=1)
        rows = np.arange(n)
        best = point[rows, nearest_point]
        source = np.where(np.isfinite(best), pack.seg_owner[nearest_point], -1)
        # The rays: the cone's two edges (exact) or the fan (rays).
        angles = bearing[:, None] + self._ray_offsets  # (N, K)
        k = angles.shape[1]
        hit, hit_owner = _ray_hits(
            np.repeat(apex[:, 0], k), np.repeat(apex[:, 1], k),
            np.cos(angles).ravel(), np.sin(angles).ravel(), pack,
        )
        hit, hit_owner = hit.reshape(n, k), hit_owner.reshape(n, k)
        first_ray = np.argmin(hit, axis=1)
        ray_best = hit[rows, first_ray]
        closer = ray_best < best
        best = np.where(closer, ray_best, best)
        source = np.where(closer, hit_owner[rows, first_ray], source)
        # An apex inside a solid polygon is inside an obstacle: the reading is 0.
        if len(pack.poly_e0):
            crossings = crossing_parity(apex, pack.poly_e0, pack.poly_e1).astype(np.intp)
            odd = np.add.reduceat(crossings, pack.poly_start, axis=1) % 2 == 1
            buried = odd.any(axis=1)
            best = np.where(buried, 0.0, best)
            source = np.where(buried, pack.poly_ids[np.argmax(odd, axis=1)], source)
        return best, source
