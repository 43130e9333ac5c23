"""Route drivers against the real chair dynamics (the FMU), no controller in the loop."""

from __future__ import annotations

import math

import pytest

from hilbench.drivers import DriverView, Limits, make_driver

fmu = pytest.importorskip("hilbench.plant.fmu")
geometry = pytest.importorskip("hilbench.world.geometry")

if not fmu.default_fmu_path().exists():
    pytest.skip("chair FMU not built (make -C fmu)", allow_module_level=True)

CYLINDERS = [geometry.Circle(4.0 * (i + 1), 0.0, 0.5) for i in range(4)]
WALLS = [geometry.Segment(-1.0, -2.5, 20.0, -2.5, thickness=0.2),
         geometry.Segment(-1.0, 2.5, 20.0, 2.5, thickness=0.2)]
# Round the cylinders left, right, left, right, as the paper's operator did (V-B).
WEAVE = [[2.5, 0.0], [4.0, 1.3], [5.5, 0.0], [8.0, -1.3], [10.5, 0.0], [12.0, 1.3],
         [13.5, 0.0], [16.0, -1.3], [18.5, 0.0], [19.0, 0.0]]


@pytest.mark.parametrize("model", ["operator", "expert"])
def test_route_drivers_weave_through_with_the_chair_dynamics(model: str) -> None:
    params = fmu.ChairModel.default_parameters()
    limits = Limits(v_max=params["v_max"], w_max=params["w_max"])
    driver = make_driver({"model": model, "waypoints": WEAVE}, seed=0, limits=limits)
    obstacles = [*CYLINDERS, *WALLS]
    world = geometry.World(obstacles)
    closest = math.inf
    with fmu.ChairModel() as chair:
        state = chair.state()
        for k in range(round(120.0 / 0.02)):
            v_d, w_d = driver.demand(
                DriverView(k * 0.02, state.x, state.y, state.heading, state.v, state.w, obstacles)
            )
            chair.set_inputs(v_d, w_d)
            state = chair.do_step(0.02)
            contact = world.clearance(geometry.chair_outline(state.x, state.y, state.heading))
            closest = min(closest, contact.distance)
            if driver.arrived and abs(state.v) < 0.01:
                break
    assert driver.arrived, f"stopped at ({state.x:.2f}, {state.y:.2f})"
    assert math.hypot(state.x - 19.0, state.y) < 0.5
    assert closest > 0.0, "the chair's outline touched an obstacle"
