"""LiveNode: the run's side of the live view (hilbench.live.server).

It adds nothing to the bus. At start it hands the live server the recorder's list of
samples (or, with the recorder in another process, a list its own subscription fills);
each step, only while a client watches, it snapshots the world's obstacles (moving ones
change mid-run, and the bus carries only where they were placed).
"""

from __future__ import annotations

from typing import Any

from hilbench.live.server import LiveServer, RunFeed
from hilbench.nodes.base import Node, RunContext
from hilbench.world.ring import default_ring

#: Obstacle snapshots at 20 Hz of sim time: a walking person moves 5 cm between them.
PERIOD_S = 0.05


class LiveNode(Node):
    """Feeds one run to the live server; costs one attribute test a step without a client."""

    name = "live"
    period = PERIOD_S

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        server: LiveServer = ctx.live
        rows = ctx.samples
        if rows is None:  # the recorder runs elsewhere: the same list, filled here
            own: list[tuple[str, Any]] = []
            ctx.bus.subscribe("**", lambda key, payload: own.append((key, payload)))
            rows = own
        chair = ctx.scenario.chair
        self.world = ctx.shared_world()
        self.feed = RunFeed(
            run_id=ctx.bus.prefix.split("/", 1)[-1], scenario=ctx.scenario.name,
            seed=ctx.seed, chair_length=chair.length, chair_width=chair.width,
            ring=default_ring(length=chair.length, width=chair.width), rows=rows)
        server.begin_run(self.feed)

    def step(self, t: float) -> None:
        feed = self.feed
        if not feed.watching or self.world is None:
            return
        obstacles = tuple(self.world.obstacles)
        last = feed.last_obstacles
        # Obstacles are immutable: a moved one is a new object, so identity tells a change.
        if last is None or len(last) != len(obstacles) or any(
                a is not b for a, b in zip(last, obstacles, strict=True)):
            feed.last_obstacles = obstacles
            feed.obstacles.append((t, obstacles))
