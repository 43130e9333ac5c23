"""What the obstacle-aware drivers perceive: nearest surface points, free run along an arc."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from hilbench.drivers.perception import arc_point, free_run, nearest_point
from hilbench.world.geometry import Circle, Polygon, Segment


def test_nearest_point_of_each_shape() -> None:
    assert nearest_point(0.0, 0.0, []) is None
    circle = nearest_point(0.0, 0.0, [Circle(3.0, 4.0, 1.0)])
    assert (circle.x, circle.y, circle.distance) == pytest.approx((2.4, 3.2, 4.0))
    wall = nearest_point(0.0, 0.0, [Segment(2.0, -1.0, 2.0, 1.0, thickness=0.4)])
    assert (wall.x, wall.y, wall.distance) == pytest.approx((1.8, 0.0, 1.8))
    square = Polygon(((1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0)))
    corner = nearest_point(0.0, 0.0, [square])
    assert (corner.x, corner.y, corner.distance) == pytest.approx((1.0, 1.0, math.sqrt(2)))
    assert nearest_point(1.5, 1.2, [square]).distance == 0.0  # inside the solid polygon
    assert nearest_point(3.0, 4.2, [Circle(3.0, 4.0, 1.0)]).distance == 0.0
    both = nearest_point(0.0, 0.0, [Circle(3.0, 4.0, 1.0), square])
    assert both.distance == pytest.approx(math.sqrt(2))


def test_unknown_obstacle_type_is_named() -> None:
    with pytest.raises(TypeError, match=r"unsupported obstacle SimpleNamespace.*Circle"):
        nearest_point(0.0, 0.0, [SimpleNamespace(a=1)])


def test_arc_point_follows_the_circle_of_its_curvature() -> None:
    x, y, heading = arc_point(0.0, 0.0, 0.0, 1.0, math.pi / 2)  # a quarter of a 1 m circle
    assert (x, y, heading) == pytest.approx((1.0, 1.0, math.pi / 2))
    assert arc_point(1.0, 2.0, math.pi, 0.0, 3.0) == pytest.approx((-2.0, 2.0, math.pi))


def test_free_run_stops_at_an_obstacle_across_the_way() -> None:
    wall = Segment(3.0, -5.0, 3.0, 5.0, thickness=0.2)
    # Straight at it: the band's edge reaches the surface (x = 2.9) at s = 2.9 - 0.45.
    run = free_run(0.0, 0.0, 0.0, 0.0, [wall], corridor=0.45, horizon=4.0, step=0.05)
    assert run == pytest.approx(2.45, abs=0.05)
    assert free_run(0.0, 0.0, math.pi, 0.0, [wall], corridor=0.45, horizon=4.0) == math.inf
    # Beyond the horizon counts as free.
    assert free_run(0.0, 0.0, 0.0, 0.0, [wall], corridor=0.45, horizon=2.0) == math.inf


def test_free_run_ignores_walls_alongside_but_not_a_cylinder_in_the_band() -> None:
    lane = [Segment(-1.0, 0.4, 9.0, 0.4), Segment(-1.0, -0.4, 9.0, -0.4)]
    assert free_run(0.0, 0.0, 0.0, 0.0, lane, corridor=0.45, horizon=5.0) == math.inf
    offset = Circle(3.0, 0.5, 0.3)  # its edge is 0.2 m off the centre line: in the band
    run = free_run(0.0, 0.0, 0.0, 0.0, [*lane, offset], corridor=0.45, horizon=5.0)
    assert 2.0 < run < 3.0
    clear = Circle(3.0, 1.2, 0.3)  # 0.9 m off the line: not in the way
    assert free_run(0.0, 0.0, 0.0, 0.0, [clear], corridor=0.45, horizon=5.0) == math.inf


def test_free_run_follows_the_arc() -> None:
    # Turning left (radius 2 m about (0, 2)): a cylinder on that circle, a quarter turn
    # (pi m) on, is in the way from 0.75 m (surface 0.3 + corridor 0.45) before it; one
    # straight ahead is not.
    on_arc = Circle(2.0, 2.0, 0.3)
    ahead = Circle(3.0, 0.0, 0.3)
    run = free_run(0.0, 0.0, 0.0, 0.5, [on_arc, ahead], corridor=0.45, horizon=5.0)
    assert run == pytest.approx(math.pi - 0.75, abs=0.15)
    assert free_run(0.0, 0.0, 0.0, 0.0, [on_arc, ahead], corridor=0.45,
                    horizon=5.0) == pytest.approx(3.0 - 0.3 - 0.45, abs=0.1)


def test_free_run_from_inside_an_obstacle_is_zero() -> None:
    assert free_run(0.0, 0.0, 0.0, 0.0, [Circle(0.1, 0.0, 0.5)], corridor=0.45,
                    horizon=2.0) == 0.0
    with pytest.raises(ValueError, match="corridor"):
        free_run(0.0, 0.0, 0.0, 0.0, [], corridor=0.0, horizon=2.0)
