"""World node: obstacles, the chair's outline, and contact with them.

See docs/design.md#physics-and-geometry and docs/design.md#verdicts.
"""

from __future__ import annotations

import struct
from typing import Any

from hilbench import bus as keys
from hilbench.nodes.base import Node, RunContext
from hilbench.world.geometry import Contact, World


class WorldNode(Node):
    """Checks the chair's outline against the world every 10 ms and publishes the contact."""

    name = "world"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.world: World = ctx.shared_world()
        self.state = ctx.bus.latest(keys.PLANT_STATE)
        self.first_collision_t: float | None = None
        #: The chair's last state and clearance this node saw (for deciding a run early).
        self.last_state: dict[str, Any] | None = None
        self.last_clearance: float | None = None
        self.length = ctx.scenario.chair.length
        self.width = ctx.scenario.chair.width
        # (pose, packed world, outline, contact) of the last check: a stopped chair in an
        # unchanged world has the same contact, so it is not recomputed.
        self._last: tuple[bytes, object, Any, Contact | None] | None = None

    def step(self, t: float) -> None:
        s = self.state.get()
        if s is None:
            return
        pose = (s["x"], s["y"], s["heading"])
        # Bitwise, so -0.0 and 0.0 (whose outlines can differ in a zero's sign) do not match.
        key = struct.pack("3d", *pose)
        pack = self.world.packed()
        last = self._last
        if last is not None and last[0] == key and last[1] is pack:
            outline, contact = last[2], last[3]
        else:
            outline, contact = self.world.chair_clearance(pose[0], pose[1], pose[2],
                                                          self.length, self.width)
            self._last = (key, pack, outline, contact)
        self.last_state = s
        if contact is None:
            return
        self.last_clearance = float(contact.distance)
        if contact.distance <= 0.0 and self.first_collision_t is None:
            self.first_collision_t = t
        self.ctx.bus.put(
            keys.WORLD_CONTACT,
            {
                "t": s["t"],
                "clearance": round(float(contact.distance), 5),
                "obstacle": contact.obstacle_index,
                "collided": bool(contact.distance <= 0.0),
                "x": s["x"], "y": s["y"], "heading": s["heading"], "v": s["v"], "w": s["w"],
                "outline": outline.round(4).tolist() if contact.distance <= 0.0 else None,
            },
        )
