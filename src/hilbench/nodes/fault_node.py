"""Fault node: what no other node sends (error frames, a babbling node), the world's
pop-ups and walkers, and the fault timeline's on/off events."""

from __future__ import annotations

from typing import Any

import can

from hilbench import bus as keys
from hilbench.nodes.base import RunContext
from hilbench.nodes.can_nodes import SEND_ONLY, CanNode

#: Zenoh key of fault events: on/off transitions, placed obstacles, effect counts.
FAULT_EVENT = "faults/event"
#: How often the count of what each fault changed is published (when it changed).
EFFECTS_PERIOD_S = 0.5


class FaultNode(CanNode):
    """Steps the fault timeline every 10 ms: extra CAN frames, world changes, events."""

    name = "faults"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        chair = ctx.scenario.chair
        limits = ctx.limits
        ctx.faults.configure(chair_length=chair.length, chair_width=chair.width,
                             v_max=getattr(limits, "v_max", 0.54),
                             w_max=getattr(limits, "w_max", 1.0), baud=ctx.baud)
        self.state = ctx.bus.latest(keys.PLANT_STATE)
        if ctx.can is not None:
            self.open_bus(ctx, SEND_ONLY)
        self.sent = 0
        self.send_failures = 0
        self.events = 0
        self.announced = False
        self.next_effects = 0.0
        self.last_effects: list[int] | None = None

    def step(self, t: float) -> None:
        if not self.announced:  # at the first step, once the recorder listens
            self.ctx.bus.put(FAULT_EVENT, {"t": round(t, 6), "event": "timeline",
                                           "faults": self.ctx.faults.describe()})
            self.announced = True
        s = self.state.get()
        if s is not None:
            self.ctx.faults.observe_state(t, s)
        world = self.ctx.world
        if world is not None:
            self.ctx.faults.world_step(t, world)
        if self.can_bus is not None:  # no bus here (the DUT's on another host): no frames
            for out in self.ctx.faults.can_extra(t):
                self._send(out.frame_id, out.data, out.is_error_frame)
        for event in self.ctx.faults.poll_events(t):
            self.ctx.bus.put(FAULT_EVENT, event)
            self.events += 1
        if t >= self.next_effects:
            self.next_effects += EFFECTS_PERIOD_S
            counts = [d.get("effects", 0) for d in self.ctx.faults.describe()]
            if counts != self.last_effects:
                self.last_effects = counts
                self.ctx.bus.put(FAULT_EVENT, {"t": round(t, 6), "event": "effects",
                                               "counts": counts})

    def _send(self, frame_id: int, data: bytes, is_error_frame: bool) -> None:
        if self.can_bus is None:
            return
        msg = can.Message(arbitration_id=frame_id, data=data, is_extended_id=False,
                          is_error_frame=is_error_frame)
        try:
            self.can_bus.send(msg)
            self.sent += 1
        except can.CanError:
            # A full bus drops the frame, as a babbling node's own queue would overflow.
            self.send_failures += 1

    def figures(self) -> dict[str, Any]:
        return {"extra_frames_sent": self.sent, "extra_frames_failed": self.send_failures,
                "events": self.events, "faults": self.ctx.faults.describe()}
