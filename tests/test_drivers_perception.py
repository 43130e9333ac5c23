"""What the obstacle-aware drivers perceive: nearest surface points and the forward cone."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from bench.drivers.perception import nearest_ahead, nearest_point
from bench.world.geometry import Circle, Polygon, Segment

CONE = math.radians(30)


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


def test_cone_sees_a_circle_ahead_but_not_behind() -> None:
    ahead = nearest_ahead(0.0, 0.0, 0.0, [Circle(3.0, 0.0, 0.5)], CONE)
    # The circle is tracked as a circumscribed 24-gon: never farther, < 0.9 % of r nearer.
    assert 2.5 - 0.009 * 0.5 <= ahead <= 2.5
    assert nearest_ahead(0.0, 0.0, math.pi, [Circle(3.0, 0.0, 0.5)], CONE) == math.inf
    # A circle whose nearest point is outside the cone but whose body pokes into it.
    grazing = nearest_ahead(0.0, 0.0, 0.0, [Circle(2.0, 1.6, 0.6)], CONE)
    assert math.isfinite(grazing) and grazing > math.hypot(2.0, 1.6) - 0.6


def test_cone_clips_a_wall_that_crosses_it() -> None:
    across = Segment(-3.0, 1.0, 3.0, 1.0)
    # Nearest point (0, 1) is beside the chair; inside the cone the wall starts at 30 deg.
    assert nearest_ahead(0.0, 0.0, 0.0, [across], CONE) == pytest.approx(2.0)
    assert nearest_ahead(0.0, 0.0, 0.0, [Segment(2.0, -5.0, 2.0, 5.0, thickness=0.2)],
                         CONE) == pytest.approx(1.9)
    assert nearest_ahead(0.0, 0.0, math.pi / 2, [across], CONE) == pytest.approx(1.0)


def test_max_range_skips_far_obstacles_without_changing_near_answers() -> None:
    world = [Circle(3.0, 0.0, 0.5), Segment(6.0, -5.0, 6.0, 5.0)]
    assert nearest_ahead(0.0, 0.0, 0.0, world, CONE, max_range=2.0) == math.inf
    assert nearest_ahead(0.0, 0.0, 0.0, world, CONE, max_range=3.0) == nearest_ahead(
        0.0, 0.0, 0.0, world, CONE
    )


def test_cone_wider_than_a_half_plane_is_refused() -> None:
    with pytest.raises(ValueError, match="half_angle"):
        nearest_ahead(0.0, 0.0, 0.0, [], math.radians(100))
