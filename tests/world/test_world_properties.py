"""The world model against brute-force dense sampling on random worlds.

The references here share no code with hilbench.world: obstacles are sampled
as dense point clouds on their surfaces, and solids are tested point by
point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hilbench.world.geometry import Circle, Obstacle, Polygon, Segment, World, chair_outline
from hilbench.world.sonar import SonarRing

SPACING = 0.001  # m between surface samples


# --- random worlds ---------------------------------------------------------------


def random_obstacle(rng: np.random.Generator, kind: str, spread: float = 3.0) -> Obstacle:
    cx, cy = rng.uniform(-spread, spread, 2)
    if kind == "circle":
        return Circle(cx, cy, rng.uniform(0.01, 0.5))
    if kind == "segment":
        angle, length = rng.uniform(0, 2 * math.pi), rng.uniform(0.2, 3.0)
        dx, dy = 0.5 * length * math.cos(angle), 0.5 * length * math.sin(angle)
        thickness = 0.0 if rng.random() < 0.5 else rng.uniform(0.02, 0.3)
        return Segment(cx - dx, cy - dy, cx + dx, cy + dy, thickness)
    count = int(rng.integers(3, 9))
    angles = np.sort(rng.uniform(0, 2 * math.pi, count))
    if kind == "convex":
        radius = rng.uniform(0.1, 0.8)
        pts = [(cx + radius * math.cos(a), cy + radius * math.sin(a)) for a in angles]
    else:  # star-shaped about its centre, so simple but usually not convex
        radii = rng.uniform(0.1, 0.9, count)
        pts = [(cx + r * math.cos(a), cy + r * math.sin(a)) for a, r in zip(angles, radii,
                                                                              strict=True)]
    return Polygon(tuple(pts))


def random_world(rng: np.random.Generator, count: int) -> World:
    kinds = ["circle", "segment", "convex", "star"]
    obstacles = []
    while len(obstacles) < count:
        try:
            obstacles.append(random_obstacle(rng, kinds[int(rng.integers(0, 4))]))
        except ValueError:
            continue  # a degenerate random polygon: draw again
    return World(obstacles)


# --- brute-force references --------------------------------------------------------


def sample_segment(a, b, spacing=SPACING) -> np.ndarray:
    n = max(2, math.ceil(math.dist(a, b) / spacing) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.asarray(a) * (1 - t) + np.asarray(b) * t


def sample_circle(cx, cy, r, spacing=SPACING) -> np.ndarray:
    n = max(16, math.ceil(2 * math.pi * r / spacing))
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)


def surface_samples(ob: Obstacle, spacing=SPACING) -> np.ndarray:
    """Points on the obstacle's surface (and, for capsules, a few just inside it)."""
    if isinstance(ob, Circle):
        return sample_circle(ob.x, ob.y, ob.radius, spacing)
    if isinstance(ob, Segment):
        r = ob.thickness / 2
        if r == 0:
            return sample_segment((ob.x0, ob.y0), (ob.x1, ob.y1), spacing)
        ux, uy = ob.x1 - ob.x0, ob.y1 - ob.y0
        norm = math.hypot(ux, uy)
        nx, ny = -uy / norm * r, ux / norm * r
        return np.concatenate([
            sample_circle(ob.x0, ob.y0, r, spacing),
            sample_circle(ob.x1, ob.y1, r, spacing),
            sample_segment((ob.x0 + nx, ob.y0 + ny), (ob.x1 + nx, ob.y1 + ny), spacing),
            sample_segment((ob.x0 - nx, ob.y0 - ny), (ob.x1 - nx, ob.y1 - ny), spacing),
        ])
    pts = ob.points
    return np.concatenate([sample_segment(pts[i], pts[(i + 1) % len(pts)], spacing)
                           for i in range(len(pts))])


def dist_to_segment(p: np.ndarray, a, b) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def inside_obstacle(ob: Obstacle, p: np.ndarray) -> np.ndarray:
    """Solid membership of points (M, 2), boundary included."""
    if isinstance(ob, Circle):
        return np.hypot(p[:, 0] - ob.x, p[:, 1] - ob.y) <= ob.radius
    if isinstance(ob, Segment):
        return dist_to_segment(p, (ob.x0, ob.y0), (ob.x1, ob.y1)) <= ob.thickness / 2 + 1e-12
    pts = np.asarray(ob.points)
    inside = np.zeros(len(p), dtype=bool)
    for i in range(len(pts)):  # even-odd rule
        (x0, y0), (x1, y1) = pts[i], pts[(i + 1) % len(pts)]
        straddle = (y0 > p[:, 1]) != (y1 > p[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x0 + (p[:, 1] - y0) * (x1 - x0) / (y1 - y0)
        inside ^= straddle & (p[:, 0] < x_at)
    return inside


def inside_rectangle(outline: np.ndarray, p: np.ndarray) -> np.ndarray:
    edges = np.roll(outline, -1, axis=0) - outline
    rel = p[:, None, :] - outline[None]
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
    return np.all(cross >= 0, axis=1)


def dist_to_outline(outline: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.min([dist_to_segment(p, outline[i], outline[(i + 1) % 4]) for i in range(4)], axis=0)


def outline_samples(outline: np.ndarray) -> np.ndarray:
    return np.concatenate([sample_segment(outline[i], outline[(i + 1) % 4]) for i in range(4)])


def brute_overlap(outline: np.ndarray, ob: Obstacle) -> bool:
    return bool(inside_obstacle(ob, outline_samples(outline)).any()
                or inside_rectangle(outline, surface_samples(ob)).any())


def brute_gap(outline: np.ndarray, ob: Obstacle) -> float:
    return float(dist_to_outline(outline, surface_samples(ob)).min())


# --- properties ----------------------------------------------------------------------


def random_pose(rng):
    return rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5), rng.uniform(-math.pi, math.pi)


@pytest.mark.parametrize("seed", range(12))
def test_clearance_matches_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    world = random_world(rng, 8)
    outline = chair_outline(*random_pose(rng))
    signed = world.distances(outline)
    for k, ob in enumerate(world.obstacles):
        if brute_overlap(outline, ob):
            assert signed[k] <= 1e-9, (k, ob)
        else:
            gap = brute_gap(outline, ob)
            # Sampling can only overestimate the gap, by at most about one spacing.
            assert gap - SPACING <= signed[k] <= gap + 1e-9, (k, ob, gap)


@pytest.mark.parametrize("seed", range(12))
def test_clearance_points_lie_on_the_surfaces(seed):
    rng = np.random.default_rng(100 + seed)
    world = random_world(rng, 6)
    outline = chair_outline(*random_pose(rng))
    c = world.clearance(outline)
    ob = world.obstacles[c.obstacle_index]
    assert c.distance == pytest.approx(world.distances(outline).min(), abs=1e-9)
    chair_point = np.array([c.point_chair])
    assert dist_to_outline(outline, chair_point)[0] == pytest.approx(0.0, abs=1e-9)
    surface = surface_samples(ob)
    assert np.linalg.norm(surface - c.point_obstacle, axis=1).min() <= SPACING
    np.testing.assert_allclose(np.subtract(c.point_chair, c.point_obstacle),
                               c.distance * np.asarray(c.normal), atol=1e-9)


def overlapping_cases(count: int):
    """(outline, obstacle) pairs that overlap by a clear margin."""
    rng = np.random.default_rng(7)
    cases = []
    kinds = ["circle", "segment", "convex", "star"]
    while len(cases) < count:
        kind = kinds[len(cases) % 4]
        try:
            ob = random_obstacle(rng, kind, spread=0.9)
        except ValueError:
            continue
        outline = chair_outline(*rng.uniform(-0.3, 0.3, 2), rng.uniform(-math.pi, math.pi))
        depth = -World([ob]).distances(outline)[0]
        if depth > 0.01:
            cases.append((kind, outline, ob, depth))
    return cases


@pytest.mark.parametrize(("kind", "outline", "ob", "depth"), overlapping_cases(40))
def test_penetration_depth_is_the_shortest_separating_push(kind, outline, ob, depth):
    world = World([ob])
    c = world.clearance(outline)
    normal = np.asarray(c.normal)
    assert c.distance == pytest.approx(-depth)
    np.testing.assert_allclose(np.subtract(c.point_chair, c.point_obstacle),
                               c.distance * normal, atol=1e-9)
    assert dist_to_outline(outline, np.array([c.point_chair]))[0] == pytest.approx(0, abs=1e-9)
    assert np.linalg.norm(surface_samples(ob) - c.point_obstacle, axis=1).min() <= SPACING
    delta = 0.004
    # Pushed a little less than the depth in any direction, the chair still overlaps...
    for angle in np.linspace(0, 2 * math.pi, 16, endpoint=False):
        push = (depth - delta) * np.array([math.cos(angle), math.sin(angle)])
        assert brute_overlap(outline + push, ob), (angle, depth)
    # ...and pushed a little more along the normal, it is clear by that little more.
    moved = outline + (depth + delta) * normal
    assert not brute_overlap(moved, ob)
    assert brute_gap(moved, ob) == pytest.approx(delta, abs=2 * SPACING)


@pytest.mark.parametrize("seed", range(20))
def test_vectorised_distances_match_the_exact_contacts(seed):
    from hilbench.world.geometry import obstacle_contact

    rng = np.random.default_rng(200 + seed)
    world = random_world(rng, 10)
    outline = chair_outline(*rng.uniform(-1.5, 1.5, 2), rng.uniform(-math.pi, math.pi))
    signed = world.distances(outline)
    exact = [obstacle_contact(outline, ob, k).distance for k, ob in enumerate(world.obstacles)]
    np.testing.assert_allclose(signed, exact, atol=1e-9)
    assert world.collides(outline) == bool(min(exact) <= 0.0)


def brute_sonar(ring: SonarRing, world: World, x, y, heading) -> np.ndarray:
    apex, bearing = ring.poses(x, y, heading)
    surface = np.concatenate([surface_samples(ob) for ob in world.obstacles])
    out = np.full(len(apex), np.inf)
    for i, spec in enumerate(ring.ring):
        rel = surface - apex[i]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        angle = np.arctan2(rel[:, 1], rel[:, 0]) - bearing[i]
        angle = (angle + math.pi) % (2 * math.pi) - math.pi
        seen = np.abs(angle) <= spec.fov / 2
        if seen.any():
            out[i] = dist[seen].min()
    return out


def sonar_cases(count: int):
    rng = np.random.default_rng(11)
    ring = SonarRing()
    cases = []
    while len(cases) < count:
        world = random_world(rng, 10)
        pose = random_pose(rng)
        apex, _ = ring.poses(*pose)
        if any(inside_obstacle(ob, apex).any() for ob in world.obstacles):
            continue  # a sensor buried in an obstacle: covered by the analytic tests
        cases.append((world, pose))
    return cases


@pytest.mark.parametrize(("world", "pose"), sonar_cases(15))
def test_sonar_matches_dense_sampling(world, pose):
    ring = SonarRing()
    got = ring.scan(world, *pose)
    ref = brute_sonar(ring, world, *pose)
    for i in range(len(got)):
        if abs(ref[i] - ring.max_range) < 2 * SPACING:
            continue  # at the range limit sampling cannot tell in from out
        if ref[i] > ring.max_range:
            assert math.isinf(got[i]), (i, got[i], ref[i])
        else:
            want = max(ref[i], ring.min_range)
            # Sampling can only overestimate, by at most about a spacing.
            assert want - 2 * SPACING <= got[i] <= want + 1e-9, (i, got[i], ref[i])
    # Each reading comes from the obstacle it names: alone, that obstacle reads the same.
    readings, sources = ring.scan_with_sources(world, *pose)
    for i, k in enumerate(sources):
        if k >= 0:
            alone = ring.scan(World([world.obstacles[k]]), *pose)[i]
            assert alone == pytest.approx(readings[i], abs=1e-12)
        else:
            assert math.isinf(readings[i])
    # The fan of rays never reads nearer than the exact cone.
    fan = SonarRing(method="rays").scan(world, *pose)
    assert np.all(fan >= got - 1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_non_convex_polygons_split_into_convex_pieces_that_tile_them(seed):
    from hilbench.world.contact import convex_pieces
    from hilbench.world.shapes import is_convex

    rng = np.random.default_rng(300 + seed)
    while True:
        try:
            star = random_obstacle(rng, "star")
            break
        except ValueError:
            continue
    pieces = convex_pieces(star)

    def area(p: np.ndarray) -> float:
        x, y = p[:, 0], p[:, 1]
        return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))

    assert all(is_convex(p) and area(p) > 0 for p in pieces)
    assert sum(area(p) for p in pieces) == pytest.approx(abs(area(np.asarray(star.points))))
    assert len(pieces) <= max(1, len(star.points) - 2)


@pytest.mark.parametrize("seed", range(6))
def test_moves_patch_the_cache_like_a_fresh_world(seed):
    rng = np.random.default_rng(400 + seed)
    world = random_world(rng, 8)
    ring = SonarRing()
    outline = chair_outline(0.0, 0.0, 0.3)
    world.clearance(outline)  # build the cache so moves patch it
    for _ in range(20):
        k = int(rng.integers(0, len(world.obstacles)))
        old = world.obstacles[k]
        kind = {Circle: "circle", Segment: "segment"}.get(type(old), "convex")
        if rng.random() < 0.3:
            kind = ["circle", "segment", "convex", "star"][int(rng.integers(0, 4))]
        try:
            world.move(k, random_obstacle(rng, kind, spread=2.0))
        except ValueError:
            continue
        fresh = World(world.obstacles)
        np.testing.assert_allclose(world.distances(outline), fresh.distances(outline))
        np.testing.assert_array_equal(ring.scan(world, 0.0, 0.0, 0.3), ring.scan(fresh, 0, 0, 0.3))
        assert world.bounds() == fresh.bounds()
