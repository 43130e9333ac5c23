"""What every node is: something the runner steps on its clock, talking over the bus."""

from __future__ import annotations

import random
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hilbench.bus import RunBus
from hilbench.faults.base import Channels
from hilbench.scenario import Scenario


@dataclass
class RunContext:
    """What a node may use: the run's bus, its folder, scenario and wiring."""

    bus: RunBus
    run_dir: Path
    scenario: Scenario
    seed: int
    can_channel: str = "vcan0"
    can: Any = None  # hilbench.vcan.backend.CanSetup; None for nodes in a process without CAN
    pty_master: int | None = None  # the ultrasonic emulator's side of the DUT's serial port
    baud: int = 230400
    options: dict[str, Any] = field(default_factory=dict)
    faults: Channels = field(default_factory=Channels)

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
