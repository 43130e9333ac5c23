"""World node: obstacles, the chair's outline, and contact with them (DESIGN 6, 8)."""

from __future__ import annotations

from bench import bus as keys
from bench.nodes.base import Node, RunContext
from bench.world.geometry import World, chair_outline


class WorldNode(Node):
    """Checks the chair's outline against the world every 10 ms and publishes the contact."""

    name = "world"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.world: World = ctx.options.setdefault("world", World(ctx.scenario.obstacles))
        self.state = ctx.bus.latest(keys.PLANT_STATE)
        self.first_collision_t: float | None = None
        self.length = ctx.scenario.chair.length
        self.width = ctx.scenario.chair.width

    def step(self, t: float) -> None:
        s = self.state.get()
        if s is None:
            return
        outline = chair_outline(s["x"], s["y"], s["heading"], self.length, self.width)
        contact = self.world.clearance(outline)
        if contact is None:
            return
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
