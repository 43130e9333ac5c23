"""Driver node: the person at the joystick, a seeded model from hilbench.drivers."""

from __future__ import annotations

from hilbench import bus as keys
from hilbench.drivers import make_driver
from hilbench.drivers.base import DriverView, Limits
from hilbench.nodes.base import Node, RunContext


class DriverNode(Node):
    """Asks the driver model for a demand every 20 ms and publishes it."""

    name = "driver"
    period = 0.02

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        limits: Limits = ctx.limits or Limits()
        self.driver = make_driver(ctx.scenario.driver, seed=ctx.seed, limits=limits)
        self.state = ctx.bus.latest(keys.PLANT_STATE)
        self.world = ctx.world

    def settled(self, t: float) -> bool:
        """Whether the driver's demand stays as it is for the rest of the run."""
        return self.driver.settled(t)

    def step(self, t: float) -> None:
        s = self.state.get() or {"x": 0.0, "y": 0.0, "heading": 0.0, "v": 0.0, "w": 0.0}
        obstacles = self.world.obstacles if self.world is not None else ()
        view = DriverView(t=t, x=s["x"], y=s["y"], heading=s["heading"], v=s["v"], w=s["w"],
                          obstacles=obstacles)
        v_d, w_d = self.ctx.faults.driver_demand(t, *self.driver.demand(view))
        self.ctx.bus.put(keys.DRIVER_DEMAND, {"t": round(t, 6), "v_d": v_d, "w_d": w_d})
