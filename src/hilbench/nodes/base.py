"""What every node is: something the runner steps on its clock, talking over the bus."""

from __future__ import annotations

import random
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hilbench.bus import RunBus
from hilbench.clock import Clock, RealTimeClock
from hilbench.faults.base import Channels
from hilbench.scenario import Scenario

if TYPE_CHECKING:
    from hilbench.drivers import Limits
    from hilbench.vcan.backend import CanSetup
    from hilbench.world import World


@dataclass
class RunContext:
    """What a node may use: the run's bus, its folder, scenario and wiring."""

    bus: RunBus
    run_dir: Path
    scenario: Scenario
    seed: int
    can_channel: str = "vcan0"
    can: CanSetup | None = None  # None for nodes in a process without CAN
    pty_master: int | None = None  # the ultrasonic emulator's side of the DUT's serial port
    pty_path: str | None = None  # the DUT's side of it (what {ultrasonic} names)
    baud: int = 230400
    #: The run's one clock (nodes in another process step on the runner's clock samples).
    clock: Clock = field(default_factory=RealTimeClock)
    limits: Limits | None = None  # the admissible (v, w) the driver models see
    world: World | None = None  # shared by this process's nodes: see shared_world()
    faults: Channels = field(default_factory=Channels)

    def shared_world(self) -> World:
        """The run's world, one object for every node of this process (made on first use)."""
        if self.world is None:
            from hilbench.world import World

            self.world = World(self.scenario.obstacles)
        return self.world

    def rng(self, node: str) -> random.Random:
        """A per-node random stream: the same seed gives the same run whatever the node order."""
        return random.Random(f"{self.seed}:{node}")


class Node(ABC):
    """A part of the bench. `step(t)` runs every `period` seconds of sim time."""

    name: str = "node"
    period: float = 0.01

    def start(self, ctx: RunContext) -> None:
        """Declare publishers/subscribers and open resources; called before t = 0."""
        self.ctx = ctx

    @abstractmethod
    def step(self, t: float) -> None:
        """Do this node's work for sim time `t`."""

    def figures(self) -> dict[str, Any]:
        """Performance figures of this node for results.json (empty by default)."""
        return {}

    def stop(self) -> None:  # noqa: B027 (most nodes hold nothing to release)
        """Release resources; must be safe to call more than once."""
