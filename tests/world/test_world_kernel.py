"""The C world kernels (src/hilbench/world/worldkernel.c) against the numpy reference.

Random worlds of every shape kind and random poses (fixed seeds), many of
them touching or overlapping: clearance, distances, collides and both sonar
methods must equal the reference to 1e-12 (in practice bit for bit), with the
same obstacle indices.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hilbench.world import kernel
from hilbench.world.geometry import Circle, Obstacle, Polygon, Segment, World, chair_outline
from hilbench.world.sonar import SonarRing

TOL = 1e-12


def random_obstacle(rng: np.random.Generator, spread: float) -> Obstacle:
    cx, cy = rng.uniform(-spread, spread, 2)
    kind = int(rng.integers(0, 5))
    if kind == 0:
        return Circle(cx, cy, rng.uniform(0.005, 0.6))
    if kind in (1, 2):
        angle, length = rng.uniform(0, 2 * math.pi), rng.uniform(0.05, 4.0)
        dx, dy = 0.5 * length * math.cos(angle), 0.5 * length * math.sin(angle)
        thickness = 0.0 if kind == 1 else rng.uniform(0.01, 0.4)
        return Segment(cx - dx, cy - dy, cx + dx, cy + dy, thickness)
    count = int(rng.integers(3, 10))
    angles = np.sort(rng.uniform(0, 2 * math.pi, count))
    radii = rng.uniform(0.1, 1.0) * np.ones(count) if kind == 3 else rng.uniform(0.1, 1.0, count)
    points = [(cx + r * math.cos(a), cy + r * math.sin(a)) for a, r in zip(angles, radii,
                                                                          strict=True)]
    if rng.random() < 0.5:
        points.reverse()  # either winding
    return Polygon(tuple(points))


def random_world(rng: np.random.Generator, count: int, spread: float = 3.0) -> World:
    obstacles: list[Obstacle] = []
    while len(obstacles) < count:
        try:
            obstacles.append(random_obstacle(rng, spread))
        except ValueError:
            continue  # a degenerate random shape: draw again
    return World(obstacles)


def random_outline(rng: np.random.Generator) -> np.ndarray:
    x, y, heading = rng.uniform(-3.5, 3.5), rng.uniform(-3.5, 3.5), rng.uniform(-4.0, 4.0)
    choice = rng.random()
    if choice < 0.7:
        return chair_outline(x, y, heading)
    if choice < 0.8:
        return chair_outline(x, y, heading)[::-1].copy()  # clockwise
    if choice < 0.9:  # a convex pentagon (the kernel takes any convex outline)
        angles = np.sort(rng.uniform(0, 2 * math.pi, 5))
        return np.column_stack([x + 0.6 * np.cos(angles), y + 0.6 * np.sin(angles)])
    return chair_outline(x, y, heading, rng.uniform(0.05, 2.0), rng.uniform(0.05, 2.0))


def close(a: float, b: float) -> bool:
    return a == b or abs(a - b) <= TOL


def assert_same_contact(got, want) -> None:
    if want is None:
        assert got is None
        return
    assert got.obstacle_index == want.obstacle_index
    assert close(got.distance, want.distance), (got, want)
    for field in ("point_chair", "point_obstacle", "normal"):
        for a, b in zip(getattr(got, field), getattr(want, field), strict=True):
            assert close(a, b), (field, got, want)


@pytest.mark.parametrize("seed", range(8))
def test_clearance_distances_collides_equal_the_reference(seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    overlapping = apart = 0
    for count in (1, 2, 5, 12, 30):
        world = random_world(rng, count)
        for _ in range(60):
            outline = random_outline(rng)
            want = world.reference_clearance(outline)
            assert_same_contact(world.clearance(outline), want)
            got_d, want_d = world.distances(outline), world.reference_distances(outline)
            assert got_d.shape == want_d.shape
            assert np.allclose(got_d, want_d, rtol=0.0, atol=TOL)
            collides = world.reference_collides(outline)
            assert world.collides(outline) == collides
            overlapping += collides
            apart += not collides
    assert overlapping > 50 and apart > 50  # both paths were exercised


def test_touching_and_grazing_poses_equal_the_reference() -> None:
    # A circle exactly on the outline's edge, a wall through a corner, a polygon's vertex on an
    # edge: ties and zero gaps, where the first least candidate must win as in numpy.
    outline = chair_outline(0.0, 0.0, 0.0)
    worlds = [
        World([Circle(0.55 + 0.2, 0.0, 0.2)]),
        World([Segment(0.55, 0.33, 2.0, 2.0)]),
        World([Polygon(((0.55, 0.0), (1.5, -0.5), (1.5, 0.5)))]),
        World([Circle(2.0, 0.0, 0.3), Circle(-2.0, 0.0, 0.3), Circle(0.0, 2.0, 0.3)]),
        World([Polygon(((-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)))]),  # inside one
    ]
    for world in worlds:
        assert_same_contact(world.clearance(outline), world.reference_clearance(outline))
        assert world.collides(outline) == world.reference_collides(outline)


def test_empty_world_and_bad_outlines() -> None:
    outline = chair_outline(0.0, 0.0, 0.0)
    empty = World()
    assert empty.clearance(outline) is None
    assert not empty.collides(outline)
    assert empty.distances(outline).shape == (0,)
    world = World([Circle(2.0, 0.0, 0.3)])
    bad = outline.copy()
    bad[2, 0] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        world.clearance(bad)
    bowtie = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    for call in (world.clearance, world.collides, world.distances):
        with pytest.raises(ValueError, match="convex"):
            call(bowtie)
    with pytest.raises(ValueError, match="outline must be an"):
        world.clearance(np.zeros((2, 2)))


@pytest.mark.parametrize("method", ["exact", "rays"])
@pytest.mark.parametrize("seed", range(6))
def test_sonar_equals_the_reference(method: str, seed: int) -> None:
    rng = np.random.default_rng(2000 + seed)
    ring = SonarRing(method=method, rays_per_beam=int(rng.integers(1, 12)))
    seen = 0
    for count in (0, 1, 4, 10, 40):
        world = random_world(rng, count, spread=4.0)
        for _ in range(40):
            pose = (rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-7, 7))
            got, got_src = ring.scan_with_sources(world, *pose)
            want, want_src = ring.reference_scan_with_sources(world, *pose)
            assert np.array_equal(np.isinf(got), np.isinf(want))
            assert np.allclose(got, want, rtol=0.0, atol=TOL, equal_nan=False)
            assert np.array_equal(got_src, want_src)
            seen += int(np.isfinite(got).sum())
    assert seen > 500  # most sensors saw something


def test_moves_rebuild_the_kernel_view() -> None:
    # A walking person: move() patches the pack; the kernel must read the new rows.
    world = World([Segment(-3.0, 1.5, 3.0, 1.5), Circle(0.0, 0.0, 0.25, name="walker")])
    ring = SonarRing()
    outline = chair_outline(0.0, -1.0, 0.3)
    for step in range(50):
        world.move(1, Circle(-2.0 + 0.08 * step, -0.2, 0.25, name="walker"))
        assert_same_contact(world.clearance(outline), world.reference_clearance(outline))
        got = ring.scan_with_sources(world, 0.0, -1.0, 0.3)
        want = ring.reference_scan_with_sources(world, 0.0, -1.0, 0.3)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_missing_library_names_the_make_command(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(kernel, "LIBRARY", tmp_path / "libworldkernel.so")
    monkeypatch.setattr(kernel, "_lib", None)
    world = World([Circle(2.0, 0.0, 0.3)])
    with pytest.raises(kernel.WorldKernelMissing, match=r"make -C src/hilbench/world"):
        world.clearance(chair_outline(0.0, 0.0, 0.0))
    with pytest.raises(kernel.WorldKernelMissing, match=r"make -C src/hilbench/world"):
        SonarRing().scan(world, 0.0, 0.0, 0.0)


def test_a_world_still_copies_and_pickles() -> None:
    # The kernel's view holds raw addresses; copies and unpickled worlds make their own.
    import copy
    import pickle

    world = World([Circle(2.0, 0.0, 0.3), Segment(-1.0, 1.0, 3.0, 1.0, 0.2)])
    outline = chair_outline(0.0, 0.0, 0.2)
    want = world.clearance(outline)
    SonarRing().scan(world, 0.0, 0.0, 0.2)
    for other in (copy.deepcopy(world), pickle.loads(pickle.dumps(world))):
        assert other.clearance(outline) == want
        assert np.array_equal(SonarRing().scan(other, 0.0, 0.0, 0.2),
                              SonarRing().scan(world, 0.0, 0.0, 0.2))


def _exact_fma(a: float, b: float, c: float) -> float:
    """a * b + c rounded once (Fraction arithmetic is exact; float() rounds to nearest)."""
    from fractions import Fraction

    return float(Fraction(a) * Fraction(b) + Fraction(c))


def test_chair_outline_is_its_documented_formula_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    for _ in range(2000):
        x, y = rng.uniform(-30, 30, 2)
        heading = rng.uniform(-10, 10)
        length, width = rng.uniform(0.2, 3.0, 2)
        c, s = math.cos(heading), math.sin(heading)
        hl, hw = 0.5 * length, 0.5 * width
        want = [(_exact_fma(py, -s, px * c) + x, _exact_fma(py, c, px * s) + y)
                for px, py in ((hl, -hw), (hl, hw), (-hl, hw), (-hl, -hw))]
        got = [tuple(p) for p in chair_outline(x, y, heading, length, width).tolist()]
        assert got == want


def test_chair_clearance_is_clearance_of_the_outline() -> None:
    rng = np.random.default_rng(12)
    for trial in range(300):
        world = random_world(rng, int(rng.integers(1, 9)), spread=2.0)
        x, y = rng.uniform(-2.5, 2.5, 2)
        heading = rng.uniform(-math.pi, math.pi)
        outline, contact = world.chair_clearance(x, y, heading, 1.1, 0.66)
        assert outline.tolist() == chair_outline(x, y, heading, 1.1, 0.66).tolist()
        assert contact == world.clearance(chair_outline(x, y, heading, 1.1, 0.66)), trial
    outline, contact = World([]).chair_clearance(0.0, 0.0, 0.0)
    assert contact is None and outline.shape == (4, 2)
    with pytest.raises(ValueError, match="non-finite"):
        World([Circle(1.0, 0.0, 0.1)]).chair_clearance(math.nan, 0.0, 0.0)
    with pytest.raises(ValueError, match="> 0 m"):
        World([Circle(1.0, 0.0, 0.1)]).chair_clearance(0.0, 0.0, 0.0, 0.0, 0.5)
