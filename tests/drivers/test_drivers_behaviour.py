"""Each driver model does what its name says, checked in a small unicycle simulation."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from hilbench.drivers import MODELS, Driver, DriverView, Limits, make_driver
from hilbench.world.geometry import Circle, Segment

LIMITS = Limits(v_max=0.54, w_max=1.0)
DT = 0.02


@dataclass
class Trace:
    """What happened in a simulated run, one row per 20 ms step."""

    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    v_d: list[float] = field(default_factory=list)
    w_d: list[float] = field(default_factory=list)

    def array(self, name: str) -> np.ndarray:
        return np.asarray(getattr(self, name))


def simulate(
    driver: Driver,
    duration: float,
    *,
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    obstacles: tuple = (),
    lag: float = 0.0,
) -> Trace:
    """Unicycle integration of the driver's demands (exact arcs), optional first-order lag."""
    x, y, heading = pose
    v = w = 0.0
    trace = Trace()
    for k in range(round(duration / DT)):
        t = k * DT
        v_d, w_d = driver.demand(DriverView(t, x, y, heading, v, w, obstacles))
        assert LIMITS.contains(v_d, w_d), (t, v_d, w_d)
        for name, value in zip(("t", "x", "y", "heading", "v_d", "w_d"),
                               (t, x, y, heading, v_d, w_d), strict=True):
            getattr(trace, name).append(value)
        keep = math.exp(-DT / lag) if lag > 0 else 0.0
        v = keep * v + (1 - keep) * v_d
        w = keep * w + (1 - keep) * w_d
        if abs(w) > 1e-9:
            x += v / w * (math.sin(heading + w * DT) - math.sin(heading))
            y -= v / w * (math.cos(heading + w * DT) - math.cos(heading))
        else:
            x += v * DT * math.cos(heading)
            y += v * DT * math.sin(heading)
        heading += w * DT
    return trace


def keypress(timeline: list[dict], **extra: object) -> Driver:
    return make_driver({"model": "keypress", "timeline": timeline, **extra}, seed=0,
                       limits=LIMITS)


def at(driver: Driver, t: float) -> tuple[float, float]:
    return driver.demand(DriverView(t, 0.0, 0.0, 0.0, 0.0, 0.0, ()))


# --- keypress ---------------------------------------------------------------------------


def test_keypress_timeline_maps_keys_to_demands() -> None:
    driver = keypress([
        {"t": 1.0, "keys": "up"}, {"t": 2.0, "keys": "left"}, {"t": 3.0, "keys": "down+right"},
        {"t": 4.0, "keys": "right"}, {"t": 5.0, "keys": ""}, {"t": 6.0, "keys": "up+left"},
    ])
    assert at(driver, 0.0) == (0.0, 0.0)  # before the first entry nothing is held
    assert at(driver, 1.0) == pytest.approx((0.54, 0.0))
    assert at(driver, 2.5) == pytest.approx((0.0, 0.5))  # left is counter-clockwise
    # A diagonal that would leave the ellipse is scaled onto it, keeping its direction.
    v, w = at(driver, 3.5)
    assert LIMITS.norm(v, w) == pytest.approx(1.0)
    assert (v, w) == pytest.approx((-0.54 / math.sqrt(1.25), -0.5 / math.sqrt(1.25)))
    assert at(driver, 4.0) == pytest.approx((0.0, -0.5))
    assert at(driver, 5.5) == (0.0, 0.0)
    v, w = at(driver, 60.0)  # the last entry holds
    assert w / v == pytest.approx(0.5 / 0.54)


def test_keypress_small_keys_stay_where_they_are() -> None:
    driver = keypress([{"t": 0.0, "keys": "up+left"}], v_key=0.2, w_key=0.3)
    assert at(driver, 0.0) == pytest.approx((0.2, 0.3))


def test_keypress_ramp_is_a_slew_of_the_stick_independent_of_query_rate() -> None:
    timeline = [{"t": 0.0, "keys": "up"}, {"t": 0.15, "keys": ""}, {"t": 1.0, "keys": "up"}]
    fine = keypress(timeline, ramp=0.5)
    fine_values = {round(k * DT, 6): at(fine, k * DT) for k in range(100)}
    # Full deflection takes 0.5 s: at 0.15 s the stick is 30 % out, then returns as fast.
    assert fine_values[0.1][0] == pytest.approx(0.2 * 0.54)
    assert fine_values[0.2][0] == pytest.approx(0.2 * 0.54)
    assert fine_values[0.3][0] == pytest.approx(0.0, abs=1e-12)
    assert fine_values[1.24][0] == pytest.approx(0.48 * 0.54)
    assert fine_values[1.5][0] == pytest.approx(0.54)
    # A caller asking every 0.3 s sees the same stick: key changes between calls count.
    coarse = keypress(timeline, ramp=0.5)
    for t in (0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8):
        assert at(coarse, t) == pytest.approx(fine_values[round(t, 6)], abs=1e-12)
    # The time of a key change is honoured even when no query lands on it.
    late = keypress(timeline, ramp=0.5)
    assert at(late, 0.0) == (0.0, 0.0)
    assert at(late, 0.2)[0] == pytest.approx(0.2 * 0.54)


# --- operator ---------------------------------------------------------------------------

SLALOM = [[3.0, 1.0], [6.0, -1.0], [9.0, 1.0], [12.0, -1.0], [14.0, 0.0]]


@pytest.mark.parametrize("lag", [0.0, 0.3])
def test_operator_reaches_every_waypoint_and_stops(lag: float) -> None:
    driver = make_driver({"model": "operator", "waypoints": SLALOM, "lookahead": 0.6},
                         seed=0, limits=LIMITS)
    trace = simulate(driver, 80.0, lag=lag)
    x, y = trace.array("x"), trace.array("y")
    for wx, wy in SLALOM[:-1]:
        # Pure pursuit cuts corners by less than its lookahead.
        assert np.min(np.hypot(x - wx, y - wy)) < 0.6
    end = np.hypot(x - SLALOM[-1][0], y - SLALOM[-1][1])
    assert end[-1] <= 0.3
    assert driver.arrived
    # Once there it lets go of the stick for good.
    first = int(np.argmax(end <= 0.3))
    assert np.all(trace.array("v_d")[first + 10:] == 0.0)
    # And it visits the waypoints in order.
    order = [int(np.argmin(np.hypot(x - wx, y - wy))) for wx, wy in SLALOM]
    assert order == sorted(order)


def test_operator_follows_a_route_that_doubles_back() -> None:
    # Out and back along two close parallel lanes, like a maze's corridors.
    route = [[5.0, 0.0], [5.0, 1.2], [0.0, 1.2]]
    driver = make_driver({"model": "operator", "waypoints": route}, seed=0, limits=LIMITS)
    trace = simulate(driver, 60.0)
    x, y = trace.array("x"), trace.array("y")
    assert np.min(np.hypot(x - 5.0, y - 0.0)) < 0.8
    assert math.hypot(x[-1] - 0.0, y[-1] - 1.2) <= 0.3


def test_operator_already_at_its_only_waypoint_has_arrived() -> None:
    driver = make_driver({"model": "operator", "waypoints": [[1.0, 2.0]]}, seed=0, limits=LIMITS)
    assert driver.demand(DriverView(0.0, 1.0, 2.0, 0.0, 0.0, 0.0, ())) == (0.0, 0.0)
    assert driver.arrived


def test_operator_behind_pivots_first() -> None:
    driver = make_driver({"model": "operator", "waypoints": [[-3.0, 0.0]]}, seed=0, limits=LIMITS)
    v, w = driver.demand(DriverView(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, ()))
    assert v == 0.0 and abs(w) == pytest.approx(0.5)


# --- naughty child ----------------------------------------------------------------------


def test_naughty_child_drives_into_the_nearest_obstacle_at_full_deflection() -> None:
    near, far = Circle(2.0, 3.0, 0.5), Circle(-5.0, -5.0, 0.5)
    wall = Segment(-10.0, 8.0, 10.0, 8.0, thickness=0.2)
    driver = make_driver({"model": "naughty_child"}, seed=0, limits=LIMITS)
    trace = simulate(driver, 20.0, obstacles=(far, near, wall))
    norms = [LIMITS.norm(v, w) for v, w in zip(trace.v_d, trace.w_d, strict=True)]
    assert min(norms) == pytest.approx(1.0, abs=1e-9)
    x, y = trace.array("x"), trace.array("y")
    gap = np.hypot(x - near.x, y - near.y) - near.radius
    touched = int(np.argmax(gap <= 0.0))
    assert gap[touched] <= 0.0, "it never reached the nearest cylinder"
    # On the way its heading converges on the cylinder and the gap only shrinks.
    assert np.all(np.diff(gap[:touched]) < 1e-9)
    bearing = np.arctan2(near.y - y, near.x - x) - trace.array("heading")
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    assert abs(bearing[touched - 1]) < math.radians(5)


def test_naughty_child_pivots_toward_an_obstacle_behind_or_reverses_into_it() -> None:
    behind_left = (Circle(-2.0, 0.5, 0.3),)
    view = DriverView(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, behind_left)
    pivot = make_driver({"model": "naughty_child"}, seed=0, limits=LIMITS).demand(view)
    assert pivot == pytest.approx((0.0, LIMITS.w_max), abs=1e-9)
    back = make_driver({"model": "naughty_child", "reverse": True}, seed=0, limits=LIMITS)
    v, w = back.demand(view)
    assert v < 0 and LIMITS.norm(v, w) == pytest.approx(1.0)
    # The obstacle is behind and to the left: swing the rear left, i.e. clockwise (w < 0).
    assert w < 0


def test_naughty_child_without_obstacles_goes_flat_out() -> None:
    driver = make_driver({"model": "naughty_child"}, seed=0, limits=LIMITS)
    assert at(driver, 0.0) == pytest.approx((LIMITS.v_max, 0.0))


# --- expert -----------------------------------------------------------------------------


def test_expert_slows_for_an_obstacle_in_its_way_and_never_reaches_it() -> None:
    blocked = (Circle(6.0, 0.0, 0.5),)
    spec = {"model": "expert", "waypoints": [[12.0, 0.0]]}
    free = simulate(make_driver(spec, seed=0, limits=LIMITS), 30.0, lag=0.3)
    slowed = simulate(make_driver(spec, seed=0, limits=LIMITS), 30.0, lag=0.3,
                      obstacles=blocked)
    cruise = 0.7 * LIMITS.v_max
    assert max(free.v_d) == pytest.approx(cruise, rel=0.02)
    gap = 6.0 - 0.5 - slowed.array("x")
    # Head-on the free run is the gap less the 0.45 m corridor: full speed beyond
    # 1.5 + 0.45 m, standstill at 0.3 + 0.45 m.
    v_d = slowed.array("v_d")
    assert v_d[gap > 2.1].max() > 0.95 * cruise
    assert np.all(v_d[gap < 1.5] < 0.8 * cruise)
    assert gap.min() > 0.75 - 0.1
    assert v_d[-1] < 0.01


def test_expert_does_not_slow_for_walls_alongside() -> None:
    beside = (Segment(0.0, 0.9, 12.0, 0.9), Segment(0.0, -0.9, 12.0, -0.9))
    spec = {"model": "expert", "waypoints": [[12.0, 0.0]]}
    trace = simulate(make_driver(spec, seed=0, limits=LIMITS), 20.0, obstacles=beside)
    assert max(trace.v_d) == pytest.approx(0.7 * LIMITS.v_max, rel=0.02)


CYLINDERS = tuple(Circle(4.0 * (i + 1), 0.0, 0.5) for i in range(4))
# Round the four cylinders left, right, left, right, 0.8 m off each surface.
WEAVE = [[2.5, 0.0], [4.0, 1.3], [5.5, 0.0], [8.0, -1.3], [10.5, 0.0], [12.0, 1.3],
         [13.5, 0.0], [16.0, -1.3], [18.5, 0.0], [19.0, 0.0]]


@pytest.mark.parametrize("model", ["expert", "novice"])
def test_careful_drivers_weave_past_obstacles_without_touching(model: str) -> None:
    spec = {"model": model, "waypoints": WEAVE}
    if model == "novice":
        spec["noise"] = 0.0
    driver = make_driver(spec, seed=0, limits=LIMITS)
    trace = simulate(driver, 150.0, lag=0.3, obstacles=CYLINDERS)
    assert driver.arrived
    x, y = trace.array("x"), trace.array("y")
    surface = np.min([np.hypot(x - c.x, y - c.y) - c.radius for c in CYLINDERS], axis=0)
    assert surface.min() > 0.33  # the chair's half-width: its sides never touch
    # And each cylinder is passed on the side the route says.
    for c, side in zip(CYLINDERS, (1, -1, 1, -1), strict=True):
        alongside = np.abs(x - c.x) < 0.1
        assert np.all(np.sign(y[alongside]) == side)


def test_blocked_expert_pivots_toward_its_aim() -> None:
    # A wall across the way 0.6 m ahead; the route leads off to the left along it.
    wall = (Segment(0.6, -3.0, 0.6, 3.0),)
    spec = {"model": "expert", "waypoints": [[0.1, 2.0]], "smoothing": 0.0}
    driver = make_driver(spec, seed=0, limits=LIMITS)
    v, w = driver.demand(DriverView(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, wall))
    assert v == 0.0 and w == pytest.approx(0.5 * LIMITS.w_max)
    # Without the wall the same pose gets a forward, turning demand.
    free = make_driver(spec, seed=0, limits=LIMITS)
    v, w = free.demand(DriverView(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, ()))
    assert v > 0.0 and w > 0.0


def test_expert_is_smoother_than_the_operator() -> None:
    spec = {"waypoints": SLALOM}
    expert = simulate(make_driver({"model": "expert", **spec}, seed=0, limits=LIMITS), 60.0)
    operator = simulate(make_driver({"model": "operator", "speed": 0.7 * 0.54, **spec},
                                    seed=0, limits=LIMITS), 60.0)
    def jerkiness(trace: Trace) -> float:
        return float(np.max(np.abs(np.diff(trace.array("w_d")))))
    assert jerkiness(expert) < 0.5 * jerkiness(operator)


# --- novice -----------------------------------------------------------------------------


def novice(**extra: object) -> Driver:
    spec = {"model": "novice", "waypoints": [[30.0, 0.0]], **extra}
    return make_driver(spec, seed=5, limits=LIMITS)


def test_novice_reacts_late() -> None:
    trace = simulate(novice(noise=0.0, reaction_time=0.8), 3.0)
    moving = np.flatnonzero(np.abs(trace.array("v_d")) > 1e-9)
    assert trace.t[moving[0]] == pytest.approx(0.8 + DT, abs=DT + 1e-9)


def test_novice_overshoots_its_intention() -> None:
    trace = simulate(novice(noise=0.0, overshoot=0.3), 10.0)
    intended = 0.5 * LIMITS.v_max
    assert max(trace.v_d) == pytest.approx(1.3 * intended, rel=0.03)
    assert trace.v_d[-1] == pytest.approx(intended, rel=0.02)  # and then settles
    calm = simulate(novice(noise=0.0, overshoot=0.0), 10.0)
    assert max(calm.v_d) <= intended * (1 + 1e-9)


def test_novice_noise_has_the_stated_spread() -> None:
    # On a long straight route the deflection noise dominates the turn demand.
    quiet = simulate(novice(noise=0.0), 40.0)
    noisy = simulate(novice(noise=0.1), 40.0)
    w_q, w_n = quiet.array("w_d")[500:], noisy.array("w_d")[500:]
    assert np.std(w_q) < 1e-6
    assert 0.05 < np.std(w_n) / LIMITS.w_max < 0.15
    # Still gets along the route despite the wobble.
    assert noisy.x[-1] > 0.7 * 0.27 * 40.0


def test_novice_arrives_and_lets_go() -> None:
    driver = make_driver({"model": "novice", "waypoints": [[3.0, 0.0], [3.0, 2.0]],
                          "noise": 0.1}, seed=2, limits=LIMITS)
    trace = simulate(driver, 60.0, lag=0.3)
    assert driver.arrived
    assert math.hypot(trace.x[-1] - 3.0, trace.y[-1] - 2.0) < 0.5
    assert trace.v_d[-100:] == [0.0] * 100 and trace.w_d[-100:] == [0.0] * 100


# --- every model, adversarially -----------------------------------------------------------

ROUTE = [[4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]
EVERY_MODEL = {
    "keypress": {"model": "keypress", "ramp": 0.3, "timeline": [
        {"t": 0.0, "keys": "up+left"}, {"t": 3.0, "keys": "down+right"},
        {"t": 6.0, "keys": "up"}, {"t": 9.0, "keys": "right"}]},
    "blind": {"model": "blind", "hold_min": 0.1, "hold_max": 0.5},
    "naughty_child": {"model": "naughty_child", "reverse": True},
    "expert": {"model": "expert", "waypoints": ROUTE, "speed": 0.54, "smoothing": 0.0},
    "novice": {"model": "novice", "waypoints": ROUTE, "speed": 0.54, "noise": 0.5,
               "overshoot": 0.9},
    "operator": {"model": "operator", "waypoints": ROUTE, "speed": 0.54, "lookahead": 0.2},
    "tremor": {"model": "tremor", "amplitude": 1.0, "frequency": 6.0,
               "base": {"model": "naughty_child"}},
    # A recording from a chair with other limits: replay must still clip onto this one.
    "replay": {"model": "replay", "samples": [[0.0, 2.0, 0.0], [1.0, -0.3, 1.5],
                                              [2.0, 0.5, 0.9]]},
}


def test_the_table_covers_every_registered_model() -> None:
    missing = set(MODELS) - set(EVERY_MODEL)
    assert not missing, f"add {sorted(missing)} to EVERY_MODEL"


@pytest.mark.parametrize("name", sorted(n for n in EVERY_MODEL if n in MODELS))
@pytest.mark.parametrize("limits", [LIMITS, Limits(v_max=1.7, w_max=0.2)])
def test_every_model_stays_inside_the_ellipse(name: str, limits: Limits) -> None:
    obstacles = (Circle(2.0, 1.0, 0.5), Segment(-3.0, 6.0, 6.0, 6.0, thickness=0.3))
    for seed in (0, 1, 2):
        driver = make_driver(EVERY_MODEL[name], seed=seed, limits=limits)
        x = y = heading = 0.0
        for k in range(2000):
            v_d, w_d = driver.demand(DriverView(k * DT, x, y, heading, 0.0, 0.0, obstacles))
            assert (v_d / limits.v_max) ** 2 + (w_d / limits.w_max) ** 2 <= 1.0
            x += v_d * DT * math.cos(heading)
            y += v_d * DT * math.sin(heading)
            heading += w_d * DT
