"""The hardware side of a split run: the DUT and what shares its CAN bus and serial port.

A HIL lab keeps the controller and its devices on one box and the simulation elsewhere.
`hilbench node hardware` runs, on the DUT's host, the nodes that must sit on the DUT's own
CAN interface and pty: the DUT launcher, the joystick, the power module, the CAN monitor
and the ultrasonic side (the emulator, simavr or a real board via `--ultrasonic serial:`).
The runner (`hilbench run --remote-node hardware`) keeps the driver, the plant, the world,
the recorder, the oracles and the driver/plant faults.

Both directions of the loop cross the network: `driver/demand` and `plant/state` go to the
hardware side; `plant/cmd`, `sonar/scan`, `can/...` and `dut/event` come back. The run has
one clock, the runner's, in real time: the hardware side steps when the runner's `clock`
sample arrives and stamps CAN frames on its own host's clock, zeroed when `t = 0` arrived
(so CAN timing is the hardware host's, later than the runner's by the one-way latency).
At the end it sends what only it knows (its nodes' verdicts: the DUT's limits and
shutdown, a babbling DUT, a lost CAN bus; its lateness; the DUT's containment) on
`node/hardware/report`, and the runner judges the run with it.

Faults that act on the hardware side's CAN bus or serial line, and world faults (the
sonar emulator on the hardware side ray-casts its own copy of the scenario's world, which
would not see a pop-up), are refused in a hardware split: the fault injector runs in the
runner only.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hilbench.bus import RunBus
from hilbench.clock import RealTimeClock
from hilbench.containment import DEFAULT_LIMITS, DutLimits
from hilbench.errors import BadInput
from hilbench.nodes.base import Node, RunContext
from hilbench.oracles import Verdict
from hilbench.scenario import Scenario

#: The name `hilbench node` and `--remote-node` know the hardware side by.
HARDWARE = "hardware"
#: The runner's nodes the hardware side runs instead (stepping order as in the runner).
HARDWARE_NODES = ("dut", "joystick", "power_module", "ultrasonic", "can_monitor")
#: What the hardware side publishes (suffixes under `hil/<run_id>/`).
REPORT_KEY = f"node/{HARDWARE}/report"
PUBLISHED_KEYS = ("plant/cmd", "sonar/scan", "can/**", "dut/event", REPORT_KEY)
#: Fault channels that act on the hardware side (the refusal's reason per channel).
REFUSED_CHANNELS: Mapping[str, str] = {
    "can": "it acts on the CAN bus of the DUT's host, and the fault injector runs in the "
           "runner",
    "ultrasonic": "it acts on the serial line of the DUT's host, and the fault injector "
                  "runs in the runner",
    "world": "the sonar on the DUT's host ray-casts its own copy of the scenario's world, "
             "which would not see it",
}
#: How long the runner waits for the report once the run has ended (the DUT's shutdown
#: grace and the last CAN frames come first).
REPORT_WAIT_S = 15.0


def check_faults(specs: Sequence[Mapping[str, Any]]) -> None:
    """BadInput (exit 2) for a fault a hardware split cannot inject, with the reason."""
    from hilbench.faults.spec import KINDS

    for spec in specs:
        kind = KINDS.get(str(spec.get("kind")))
        if kind is not None and kind.channel in REFUSED_CHANNELS:
            raise BadInput(f"fault {spec.get('kind')}:{spec.get('target')}: not supported with "
                           f"--remote-node {HARDWARE} ({REFUSED_CHANNELS[kind.channel]}); "
                           f"run it in one process, or use driver_* and plant_* faults")


@contextlib.contextmanager
def hardware_nodes(bus: RunBus, out: Path, scenario: Scenario, seed: int,
                   controller: str | None, can_backend: str = "auto",
                   can_channel: str | None = None, ultrasonic: str = "emulated",
                   baud: int = 230400, limits: DutLimits = DEFAULT_LIMITS,
                   ) -> Iterator[tuple[list[Node], RealTimeClock, dict[str, Any]]]:
    """The hardware side's nodes started on their own CAN interface and pty (the DUT
    listening), with the clock they stamp on and what CAN backend they got; stopped (the
    DUT ended) on exit."""
    from hilbench.nodes.pty_port import PtyPort
    from hilbench.runner import chair_limits, make_nodes
    from hilbench.vcan.backend import open_can
    from hilbench.world.geometry import World

    out.mkdir(parents=True, exist_ok=True)
    channel = can_channel or "vcan0"
    clock = RealTimeClock()
    nodes = make_nodes(HARDWARE_NODES, controller, ultrasonic, limits)
    started: list[Node] = []
    with contextlib.ExitStack() as stack:
        can_setup = stack.enter_context(open_can(
            can_backend, [channel], existing=can_channel is not None or controller is None))
        port = PtyPort()
        stack.callback(port.close)
        ctx = RunContext(bus=bus, run_dir=out, scenario=scenario, seed=seed,
                         can_channel=channel, can=can_setup, pty_master=port.master,
                         pty_path=port.path, port=port, baud=baud, clock=clock,
                         limits=chair_limits(scenario), world=World(scenario.obstacles))
        can_info = {"kind": can_setup.kind, "reason": can_setup.reason,
                    "isolated": can_setup.isolated}
        try:
            for node in nodes:  # the DUT first: it is listening by t = 0
                started.append(node)
                node.start(ctx)
            yield nodes, clock, can_info
        finally:
            for node in reversed(started):
                with contextlib.suppress(Exception):
                    node.stop()


def report(nodes: Sequence[Node], clock: RealTimeClock,
           can_info: Mapping[str, Any]) -> dict[str, Any]:
    """What the runner needs of the stopped hardware side to judge the run."""
    from hilbench.nodes.dut import DutNode

    dut = next((n for n in nodes if isinstance(n, DutNode)), None)
    verdicts = [v.as_dict() for n in nodes if hasattr(n, "verdicts") for v in n.verdicts()]
    return {"t": 0.0, "verdicts": verdicts,
            "lateness_ms": {n: asdict(s) for n, s in clock.lateness().items()},
            "figures": {n.name: f for n in nodes if (f := n.figures())},
            "containment": dut.containment if dut is not None else {},
            "dut": dut.template if dut is not None and dut.template else "external",
            "can_backend": dict(can_info)}


class HardwareReport:
    """The runner's side: waits for the hardware side's report after the run."""

    def __init__(self, bus: RunBus) -> None:
        self._reports: queue.SimpleQueue[tuple[str, dict]] = bus.queue(REPORT_KEY)
        self.value: dict[str, Any] | None = None
        self._lock = threading.Lock()

    def wait(self, timeout: float = REPORT_WAIT_S) -> dict[str, Any] | None:
        """The report, or None if the hardware side sent none in `timeout` seconds."""
        with contextlib.suppress(queue.Empty):
            self.value = self._reports.get(timeout=timeout)[1]
        return self.value

    def verdicts(self) -> list[Verdict]:
        """The hardware side's own verdicts, or a failing one if its report never came."""
        if self.value is None:
            return [Verdict("bench_remote", False,
                            "BENCH_FAULT: the hardware side sent no report at the end of the "
                            "run (its DUT's limits, shutdown and CAN health are unknown)",
                            {"node": HARDWARE})]
        return [Verdict(v["name"], bool(v["passed"]), str(v["detail"]), dict(v["data"]))
                for v in self.value.get("verdicts", [])]

    def lateness(self) -> dict[str, dict[str, Any]]:
        """The hardware side's step lateness, its nodes named `hardware/NODE`."""
        if self.value is None:
            return {}
        return {f"{HARDWARE}/{n}": s for n, s in self.value.get("lateness_ms", {}).items()}
