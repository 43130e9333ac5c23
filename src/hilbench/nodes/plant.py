"""Plant node: the chair's physics, the FMU through fmpy, stepped every 10 ms."""

from __future__ import annotations

from dataclasses import fields

from hilbench import bus as keys
from hilbench.nodes.base import Node, RunContext
from hilbench.plant.fmu import ChairModel, ChairState

# The state's fields in declaration order (what dataclasses.asdict gives, without its
# per-value deep copy: they are floats); ChairModel.advance returns them in this order.
_STATE_FIELDS = tuple(f.name for f in fields(ChairState))
_NO_COMMAND = {"v_cmd": 0.0, "w_cmd": 0.0}


class PlantNode(Node):
    """Applies the power module's command to the FMU and publishes the chair's state."""

    name = "plant"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        chair = ctx.scenario.chair
        params = {"x0": chair.x, "y0": chair.y, "heading0": chair.heading}
        params.update(chair.parameters)
        self.model = ChairModel(parameters=params, instance_name=f"chair-{ctx.scenario.name}")
        self.cmd = ctx.bus.latest(keys.PLANT_CMD)
        self.param_changes = ctx.bus.queue("plant/parameter")
        self.slope = 0.0
        state = self.model.state()
        self._publish(0.0, [getattr(state, name) for name in _STATE_FIELDS])

    def step(self, t: float) -> None:
        while not self.param_changes.empty():  # mid-run changes (faults): slope, time constants
            _key, change = self.param_changes.get()
            if change.get("name") == "slope":
                self.slope = float(change["value"])
            else:
                self.model.set_parameter(str(change["name"]), float(change["value"]))
        extra = self.ctx.faults.plant_step(t, self.model)
        if "slope" in extra:
            self.slope = float(extra["slope"])
        cmd = self.cmd.get() or _NO_COMMAND
        model = self.model
        model.set_inputs(float(cmd["v_cmd"]), float(cmd["w_cmd"]), self.slope)
        self._publish(t + self.period, model.advance(self.period))

    def _publish(self, t: float, values: list[float]) -> None:
        sample = dict(zip(_STATE_FIELDS, values, strict=True))
        sample["t"] = round(t, 6)
        self.ctx.bus.put(keys.PLANT_STATE, sample)

    def stop(self) -> None:
        model = getattr(self, "model", None)
        if model is not None:
            model.terminate()
