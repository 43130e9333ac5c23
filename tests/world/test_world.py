"""The world model against hand-computed geometry: outlines, clearance, collisions, sonar."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hilbench.world.geometry import (
    Circle,
    Polygon,
    Segment,
    World,
    chair_outline,
    obstacle_contact,
)
from hilbench.world.ring import default_ring
from hilbench.world.sonar import SonarRing

HALF_L, HALF_W = 0.55, 0.33
RING = default_ring()


def at_chair(x: float, y: float, heading: float, bx: float, by: float) -> tuple[float, float]:
    """A body-frame point in the world for a chair at (x, y, heading)."""
    c, s = math.cos(heading), math.sin(heading)
    return x + c * bx - s * by, y + s * bx + c * by


# --- outline --------------------------------------------------------------------


def test_outline_is_ccw_rectangle_around_the_centre():
    o = chair_outline(0.0, 0.0, 0.0)
    assert o.shape == (4, 2)
    np.testing.assert_allclose(o, [[0.55, -0.33], [0.55, 0.33], [-0.55, 0.33], [-0.55, -0.33]])
    x, y = o[:, 0], o[:, 1]
    area = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    assert area == pytest.approx(1.10 * 0.66)  # positive: counter-clockwise


def test_outline_rotates_about_its_centre():
    o = chair_outline(2.0, -1.0, math.pi / 2, length=1.0, width=0.5)
    np.testing.assert_allclose(o.mean(axis=0), [2.0, -1.0])
    np.testing.assert_allclose(o[0], [2.25, -0.5])  # front-right corner now points +y, right is +x
    np.testing.assert_allclose(o[1], [1.75, -0.5])


def test_outline_rejects_bad_size():
    with pytest.raises(ValueError, match="length and width"):
        chair_outline(0, 0, 0, length=0.0)


# --- clearance and collision ------------------------------------------------------


def test_circle_ahead_gap_and_points():
    world = World([Circle(2.0, 0.0, 0.5)])
    c = world.clearance(chair_outline(0, 0, 0))
    assert c is not None and c.obstacle_index == 0
    assert c.distance == pytest.approx(2.0 - 0.5 - HALF_L)
    assert c.point_chair == pytest.approx((0.55, 0.0))
    assert c.point_obstacle == pytest.approx((1.5, 0.0))
    assert not world.collides(chair_outline(0, 0, 0))


def test_circle_off_a_corner():
    # Centre 1 m along both axes from the front-left corner.
    world = World([Circle(1.55, 1.33, 0.2)])
    c = world.clearance(chair_outline(0, 0, 0))
    assert c.distance == pytest.approx(math.sqrt(2.0) - 0.2)
    assert c.point_chair == pytest.approx((0.55, 0.33))


def test_circle_overlapping_an_edge_gives_minus_the_depth():
    world = World([Circle(0.65, 0.0, 0.2)])  # 0.1 m beyond the front, reaching 0.1 m into the chair
    c = world.clearance(chair_outline(0, 0, 0))
    assert c.distance == pytest.approx(-0.1)
    assert world.collides(chair_outline(0, 0, 0))


def test_circle_centre_inside_the_chair():
    world = World([Circle(0.45, 0.0, 0.05)])  # centre 0.1 m inside the front edge
    c = world.clearance(chair_outline(0, 0, 0))
    assert c.distance == pytest.approx(-(0.1 + 0.05))
    assert c.normal == pytest.approx((-1.0, 0.0))  # push the chair backwards to clear it


def test_touching_counts_as_collision():
    world = World([Circle(0.75, 0.0, 0.2)])
    assert world.clearance(chair_outline(0, 0, 0)).distance == pytest.approx(0.0, abs=1e-12)
    assert world.collides(chair_outline(0, 0, 0))


def test_rotated_chair_against_a_circle():
    heading = math.radians(90.0)
    world = World([Circle(1.0, 3.0, 0.25)])
    c = world.clearance(chair_outline(1.0, 1.0, heading))
    assert c.distance == pytest.approx(3.0 - 1.0 - 0.55 - 0.25)
    assert c.point_chair == pytest.approx((1.0, 1.55))


def test_thick_wall_is_a_capsule():
    wall = Segment(-2.0, 1.0, 2.0, 1.0, thickness=0.2)
    world = World([wall])
    assert world.clearance(chair_outline(0, 0, 0)).distance == pytest.approx(1.0 - 0.1 - 0.33)
    # Past the wall's end the capsule is round: distance from the end point minus the half width.
    end_on = World([Segment(2.0, 0.0, 5.0, 0.0, thickness=0.2)])
    assert end_on.clearance(chair_outline(0, 0, 0)).distance == pytest.approx(2.0 - 0.55 - 0.1)


def test_wall_at_an_angle_touches_the_nearest_corner():
    # A wall through (1.5, 0) at 45 deg: nearest chair point is the front-right corner.
    wall = Segment(1.5 - 3.0, -3.0, 1.5 + 3.0, 3.0)
    c = World([wall]).clearance(chair_outline(0, 0, 0))
    expected = abs((0.55 - 1.5) - (-0.33)) / math.sqrt(2.0)  # |dx - dy| / sqrt 2 to x - y = 1.5
    assert c.distance == pytest.approx(expected)
    assert c.point_chair == pytest.approx((0.55, -0.33))


def test_wall_through_the_chair_collides():
    world = World([Segment(0.0, -2.0, 0.0, 2.0)])
    c = world.clearance(chair_outline(0, 0, 0))
    assert c.distance == pytest.approx(-0.55)  # slide the chair half its length to clear it
    assert world.collides(chair_outline(0, 0, 0))


def test_polygon_gap_and_overlap():
    square = Polygon(((1.0, -0.2), (1.5, -0.2), (1.5, 0.2), (1.0, 0.2)))
    world = World([square])
    assert world.clearance(chair_outline(0, 0, 0)).distance == pytest.approx(0.45)
    assert world.clearance(chair_outline(0.6, 0, 0)).distance == pytest.approx(-0.15)
    # The square sticks out 0.2 m on the chair's left when slid sideways; depth is the smaller push.
    assert world.clearance(chair_outline(1.25, 0.45, 0)).distance == pytest.approx(-0.08)


def test_concave_polygon_with_the_chair_in_its_notch():
    # A U opening towards -x; the chair sits in its notch, 0.1 m from the bottom and the arms.
    u_shape = Polygon(
        ((-1.0, 0.5), (1.0, 0.5), (1.0, -0.5), (-1.0, -0.5), (-1.0, -0.4), (0.75, -0.4),
         (0.75, 0.4), (-1.0, 0.4))
    )
    world = World([u_shape])
    c = world.clearance(chair_outline(0.1, 0.0, 0.0, width=0.6))
    assert c.distance == pytest.approx(0.75 - 0.65)
    # Shifted so the front edge is 0.05 m into the U's bottom: collides, a small depth.
    inside = world.clearance(chair_outline(0.25, 0.0, 0.0, width=0.6))
    assert inside.distance < 0.0
    assert world.collides(chair_outline(0.25, 0.0, 0.0, width=0.6))


def test_chair_wholly_inside_a_polygon_collides():
    room = Polygon(((-5, -5), (5, -5), (5, 5), (-5, 5)))
    world = World([room])
    assert world.collides(chair_outline(0, 0, 0.3))
    assert world.clearance(chair_outline(0, 0, 0)).distance == pytest.approx(-(5.0 + 0.33))


def test_nearest_of_several_and_per_obstacle_distances():
    world = World([Circle(3.0, 0.0, 0.1), Circle(0.0, 1.0, 0.1), Segment(-3, -1, 3, -1)])
    d = world.distances(chair_outline(0, 0, 0))
    np.testing.assert_allclose(d, [3.0 - 0.1 - 0.55, 1.0 - 0.1 - 0.33, 1.0 - 0.33])
    c = world.clearance(chair_outline(0, 0, 0))
    assert c.obstacle_index == 1


def test_empty_world():
    world = World()
    assert world.clearance(chair_outline(0, 0, 0)) is None
    assert not world.collides(chair_outline(0, 0, 0))
    assert world.bounds() == (0.0, 0.0, 0.0, 0.0)


def test_bounds_cover_every_shape():
    world = World([Circle(1, 1, 0.5), Segment(-2, 0, 0, 3, thickness=0.2),
                   Polygon(((4, -1), (5, -1), (5, 0)))])
    assert world.bounds() == pytest.approx((-2.1, -1.0, 5.0, 3.1))


def test_contact_points_are_consistent():
    world = World([Polygon(((1.0, 0.5), (2.0, 1.5), (1.2, 2.0)))])
    c = world.clearance(chair_outline(0, 0, 0.2))
    diff = np.subtract(c.point_chair, c.point_obstacle)
    np.testing.assert_allclose(diff, c.distance * np.asarray(c.normal), atol=1e-12)


def test_non_convex_outline_rejected():
    arrow = np.array([[0, 0], [2, 1], [0, 2], [1, 1]], dtype=float)
    with pytest.raises(ValueError, match="convex"):
        obstacle_contact(arrow, Circle(5, 5, 1))
    with pytest.raises(ValueError, match="outline must be"):
        World([Circle(5, 5, 1)]).clearance(np.zeros((2, 2)))


# --- mutation --------------------------------------------------------------------


def test_add_move_remove():
    outline = chair_outline(0, 0, 0)
    world = World()
    post = world.add(Circle(2.0, 0.0, 0.1))
    person = world.add(Circle(0.0, 3.0, 0.25, name="person"))
    assert (post, person) == (0, 1)
    assert world.clearance(outline).obstacle_index == post
    world.move(person, Circle(0.0, 0.7, 0.25, name="person"))  # walks up to the chair
    assert world.clearance(outline).obstacle_index == person
    assert world.clearance(outline).distance == pytest.approx(0.7 - 0.25 - 0.33)
    world.move(person, Circle(0.0, 0.4, 0.25, name="person"))
    assert world.collides(outline)
    removed = world.remove(post)
    assert removed == Circle(2.0, 0.0, 0.1)
    assert len(world.obstacles) == 1 and world.obstacles[0].name == "person"
    assert world.clearance(outline).obstacle_index == 0  # indices shift like list.pop
    world.remove(0)
    assert world.clearance(outline) is None


def test_direct_list_edits_are_seen():
    outline = chair_outline(0, 0, 0)
    world = World([Circle(2.0, 0.0, 0.1)])
    assert not world.collides(outline)
    world.obstacles[0] = Circle(0.5, 0.0, 0.1)
    assert world.collides(outline)
    world.obstacles.append(Circle(-3.0, 0.0, 0.1))
    assert len(world.distances(outline)) == 2


def test_mutation_errors_name_the_problem():
    world = World([Circle(1, 1, 0.1)])
    with pytest.raises(IndexError, match="out of range"):
        world.move(3, Circle(0, 0, 1))
    with pytest.raises(IndexError, match="out of range"):
        world.remove(-1)
    with pytest.raises(TypeError, match="not an obstacle"):
        world.add((1.0, 2.0))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"obstacles\[1\]: not an obstacle"):
        World([Circle(1, 1, 0.1), "wall"])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="heading must be finite"):
        SONAR.scan(world, 0.0, 0.0, math.nan)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Circle(0, 0, 0), "Circle.radius must be > 0"),
        (lambda: Circle(math.nan, 0, 1), "Circle.x must be finite"),
        (lambda: Segment(1, 1, 1, 1), "zero length"),
        (lambda: Segment(0, 0, 1, 1, thickness=-0.1), "thickness must be >= 0"),
        (lambda: Polygon(((0, 0), (1, 1))), "at least 3 vertices"),
        (lambda: Polygon(((0, 0), (1, 1), (2, 2))), "no area"),
        (lambda: Polygon(((0, 0), (1, 1), (1, 0), (0, 1))), "cross"),
        (lambda: Polygon(((0, 0), (1,), (1, 0))), r"points\[1\]"),
        (lambda: Polygon(((0, 0), (1, 0), (1, 0), (1, 1))), r"points\[2\] repeats"),
    ],
)
def test_bad_shapes_are_rejected(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_polygon_normalises_points():
    p = Polygon([[0, 0], [1, 0], [1, 1], [0, 0]])  # lists, explicitly closed
    assert p.points == ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0))
    hash(p)


# --- sonar ----------------------------------------------------------------------

SONAR = SonarRing()


def circle_on_beam(x, y, heading, spec, gap, radius=0.1, offset=0.0):
    """A circle whose nearest point is `gap` from sensor `spec`, `offset` rad off its axis."""
    ax, ay = at_chair(x, y, heading, spec.x, spec.y)
    b = heading + spec.bearing + offset
    return Circle(ax + (gap + radius) * math.cos(b), ay + (gap + radius) * math.sin(b), radius)


@pytest.mark.parametrize("index", range(12))
def test_circle_straight_ahead_of_each_sensor(index):
    spec = RING[index]
    world = World([circle_on_beam(0, 0, 0, spec, 1.2)])
    readings = SONAR.scan(world, 0, 0, 0)
    assert readings.shape == (12,)
    assert readings[index] == pytest.approx(1.2)
    # The sensors opposite cannot see it.
    assert math.isinf(readings[(index + 6) % 12])


@pytest.mark.parametrize("index", [0, 2, 5, 7, 11])
def test_rotated_and_moved_chair(index):
    x, y, heading = 3.0, -2.0, math.radians(130.0)
    world = World([circle_on_beam(x, y, heading, RING[index], 0.8, radius=0.3)])
    assert SONAR.scan(world, x, y, heading)[index] == pytest.approx(0.8)


def test_thin_post_near_the_edge_of_a_beam():
    spec = RING[0]
    inside = World([circle_on_beam(0, 0, 0, spec, 2.0, radius=0.005, offset=math.radians(22.0))])
    assert SONAR.scan(inside, 0, 0, 0)[0] == pytest.approx(2.0)
    outside = World([circle_on_beam(0, 0, 0, spec, 2.0, radius=0.005, offset=math.radians(-23.5))])
    assert math.isinf(SONAR.scan(outside, 0, 0, 0)[0])


def test_circle_poking_into_the_cone_reads_its_edge_ray_hit():
    # Centre 30 deg off the axis, 1.5 m away, radius 0.3: only its rim enters the 22.5 deg cone.
    spec = RING[0]
    distance, radius, off = 1.5, 0.3, math.radians(30.0)
    world = World([Circle(spec.x + distance * math.cos(off), spec.y + distance * math.sin(off),
                          radius)])
    gamma = math.radians(7.5)  # angle between the centre and the cone's edge ray
    expected = distance * math.cos(gamma) - math.sqrt(radius**2 - (distance * math.sin(gamma)) ** 2)
    assert SONAR.scan(world, 0, 0, 0)[0] == pytest.approx(expected)


def test_wall_at_an_angle():
    apex_x = RING[0].x  # 0.55: the front sensor on the front edge
    perp_steep = (2.0 - apex_x) * math.sin(math.radians(80.0))
    # At 80 deg the wall's normal (-10 deg) is inside the cone: the perpendicular foot is read.
    steep = Segment(2.0 - 5 * math.cos(math.radians(80)), -5 * math.sin(math.radians(80)),
                    2.0 + 5 * math.cos(math.radians(80)), 5 * math.sin(math.radians(80)))
    assert SONAR.scan(World([steep]), 0, 0, 0)[0] == pytest.approx(perp_steep)
    # At 60 deg the normal (-30 deg) is outside: the nearest point is on the -22.5 deg edge ray.
    perp = (2.0 - apex_x) * math.sin(math.radians(60.0))
    shallow = Segment(2.0 - 5 * math.cos(math.radians(60)), -5 * math.sin(math.radians(60)),
                      2.0 + 5 * math.cos(math.radians(60)), 5 * math.sin(math.radians(60)))
    assert SONAR.scan(World([shallow]), 0, 0, 0)[0] == pytest.approx(perp / math.cos(
        math.radians(7.5)))


def test_wall_thickness_brings_the_surface_closer():
    thin = World([Segment(2.0, -3.0, 2.0, 3.0)])
    thick = World([Segment(2.0, -3.0, 2.0, 3.0, thickness=0.3)])
    assert SONAR.scan(thin, 0, 0, 0)[0] == pytest.approx(1.45)
    assert SONAR.scan(thick, 0, 0, 0)[0] == pytest.approx(1.30)


def test_polygon_vertex_between_rays():
    # A diamond whose near vertex is 1.5 m from the front sensor, 3 deg off its axis.
    spec = RING[0]
    off = math.radians(3.0)
    vx, vy = spec.x + 1.5 * math.cos(off), spec.y + 1.5 * math.sin(off)
    diamond = Polygon(((vx, vy), (vx + 0.4, vy + 0.4), (vx + 0.8, vy), (vx + 0.4, vy - 0.4)))
    world = World([diamond])
    assert SONAR.scan(world, 0, 0, 0)[0] == pytest.approx(1.5)
    # The fan of 9 rays (5.6 deg apart) misses the vertex and reads further away.
    fan = SonarRing(method="rays", rays_per_beam=9).scan(world, 0, 0, 0)[0]
    assert fan > 1.5 + 1e-3


def test_rays_method_keeps_thin_posts():
    # A 5 mm post between two of the nine rays is still seen by the fan.
    spec = RING[0]
    world = World([circle_on_beam(0, 0, 0, spec, 2.5, radius=0.005, offset=math.radians(2.8))])
    assert SonarRing(method="rays").scan(world, 0, 0, 0)[0] == pytest.approx(2.5)


def test_nothing_in_range_reads_inf():
    assert np.all(np.isinf(SONAR.scan(World(), 0, 0, 0)))
    far = World([circle_on_beam(0, 0, 0, RING[0], 2.81)])
    assert math.isinf(SONAR.scan(far, 0, 0, 0)[0])
    edge = World([circle_on_beam(0, 0, 0, RING[0], 2.79)])
    assert SONAR.scan(edge, 0, 0, 0)[0] == pytest.approx(2.79)


def test_very_close_is_clipped_to_min_range():
    close = World([circle_on_beam(0, 0, 0, RING[3], 0.01)])
    assert SONAR.scan(close, 0, 0, 0)[3] == pytest.approx(0.04)
    # A sensor whose mounting point is inside an obstacle reads the minimum too.
    touching = World([Circle(RING[3].x, RING[3].y, 0.2)])
    assert SONAR.scan(touching, 0, 0, 0)[3] == pytest.approx(0.04)


def test_sensor_inside_a_solid_polygon_reads_min_range():
    room = Polygon(((-5, -5), (5, -5), (5, 5), (-5, 5)))
    assert np.all(SONAR.scan(World([room]), 0, 0, 0) == pytest.approx(0.04))


def test_chair_body_is_ignored_and_custom_ranges_apply():
    ring = SonarRing(min_range=0.1, max_range=1.0)
    world = World([circle_on_beam(0, 0, 0, RING[6], 0.05), circle_on_beam(0, 0, 0, RING[0], 1.5)])
    readings = ring.scan(world, 0, 0, 0)
    assert readings[6] == pytest.approx(0.1)
    assert math.isinf(readings[0])


def test_sonar_sees_moved_obstacles():
    world = World([circle_on_beam(0, 0, 0, RING[0], 2.0)])
    assert SONAR.scan(world, 0, 0, 0)[0] == pytest.approx(2.0)
    world.move(0, circle_on_beam(0, 0, 0, RING[0], 0.5))
    assert SONAR.scan(world, 0, 0, 0)[0] == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"ring": []}, "ring is empty"),
        ({"min_range": 3.0}, "min_range < max_range"),
        ({"method": "cone"}, "method must be"),
        ({"method": "rays", "rays_per_beam": 0}, "rays_per_beam"),
    ],
)
def test_sonar_rejects_bad_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SonarRing(**kwargs)


def test_scan_reports_which_obstacle_each_sensor_sees():
    world = World([
        Segment(-5.0, 5.0, 5.0, 5.0),  # out of range everywhere
        circle_on_beam(0, 0, 0, RING[0], 1.0),
        circle_on_beam(0, 0, 0, RING[6], 0.5),
    ])
    readings, sources = SONAR.scan_with_sources(world, 0, 0, 0)
    assert (readings[0], sources[0]) == (pytest.approx(1.0), 1)
    assert (readings[6], sources[6]) == (pytest.approx(0.5), 2)
    assert sources[3] == -1 and math.isinf(readings[3])
    np.testing.assert_array_equal(readings, SONAR.scan(world, 0, 0, 0))
    buried = World([Circle(9, 9, 1), Polygon(((-5, -5), (5, -5), (5, 5), (-5, 5)))])
    assert np.all(SONAR.scan_with_sources(buried, 0, 0, 0)[1] == 1)
