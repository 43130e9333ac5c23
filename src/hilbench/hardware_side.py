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

Faults: both sides build the run's fault injector from the same fault list (the
scenario's and `--fault`, given to both) and seed, and each applies the faults of its own
channels: the runner the driver and plant faults, the hardware side the CAN faults (in the
joystick's and power module's senders, and error frames, bus off and a babbling node from
its own fault sender) and the serial faults (readings, bytes, the board unplugged). Each
fault's randomness is its own stream (seed, index), so it draws what it would in one
process. The hardware side's counts of what its faults changed come back in its report
and are merged into the fault timeline the oracles read. A report whose fault list is not
the runner's is a failing `bench_remote` verdict. World faults are refused (exit 2): the
sonar on the hardware side ray-casts its own copy of the scenario's world, which would not
see a pop-up or a walker.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hilbench.bus import RunBus
from hilbench.clock import RealTimeClock
from hilbench.containment import DEFAULT_LIMITS, DutLimits
from hilbench.errors import BadInput
from hilbench.faults.base import Channels
from hilbench.nodes import HARDWARE
from hilbench.nodes.base import Node, RunContext
from hilbench.nodes.fault_node import FaultNode
from hilbench.oracles import Verdict
from hilbench.scenario import Scenario

#: The runner's nodes the hardware side runs instead (stepping order as in the runner).
HARDWARE_NODES = ("dut", "joystick", "power_module", "ultrasonic", "can_monitor")
#: What the hardware side publishes (suffixes under `hil/<run_id>/`).
REPORT_KEY = f"node/{HARDWARE}/report"
PUBLISHED_KEYS = ("plant/cmd", "sonar/scan", "can/**", "dut/event", REPORT_KEY)
#: Fault channels a hardware split cannot inject (the refusal's reason per channel).
REFUSED_CHANNELS: Mapping[str, str] = {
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
            raise BadInput(f"fault {spec.get('kind')}:{spec.get('target')}: not supported in a "
                           f"hardware split (--remote-node {HARDWARE}: "
                           f"{REFUSED_CHANNELS[kind.channel]}); run it in one process, or "
                           f"use driver, plant, CAN and serial faults")


def check_runner_options(ultrasonic: str, can_channel: str | None) -> None:
    """BadInput for runner options that belong to the hardware side in a hardware split."""
    given = [f for f, v in (("--ultrasonic", ultrasonic != "emulated"),
                            ("--can", can_channel is not None)) if v]
    if given:
        raise BadInput(f"{', '.join(given)}: with --remote-node {HARDWARE} the DUT's serial "
                       f"port and CAN interface are on the hardware side; give them to "
                       f"`hilbench node {HARDWARE}` there")


def fault_tables(specs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The fault list as both sides compare it (validated, defaults filled in)."""
    from hilbench.faults.spec import validate_specs

    return [s.as_table() for s in validate_specs(list(specs), "faults")]


@dataclass
class HardwareSide:
    """The started hardware side: its nodes in stepping order, the clock they stamp on,
    the CAN backend they got and the fault hooks they route through."""

    nodes: list[Node]
    clock: RealTimeClock
    can_info: dict[str, Any]
    faults: Channels
    fault_list: list[dict[str, Any]]


class HardwareFaultNode(FaultNode):
    """The fault node's CAN part on the DUT's host: error frames, bus off, a babbling
    node. The timeline's events are the runner's fault node's to publish."""

    def step(self, t: float) -> None:
        for out in self.ctx.faults.can_extra(t):
            self._send(out.frame_id, out.data, out.is_error_frame)


@contextlib.contextmanager
def hardware_nodes(bus: RunBus, out: Path, scenario: Scenario, seed: int,
                   controller: str | None, can_backend: str = "auto",
                   can_channel: str | None = None, ultrasonic: str = "emulated",
                   baud: int = 230400, limits: DutLimits = DEFAULT_LIMITS,
                   faults: Sequence[Mapping[str, Any]] = (),
                   ) -> Iterator[HardwareSide]:
    """The hardware side's nodes started on their own CAN interface and pty (the DUT
    listening), with the clock they stamp on and what CAN backend they got; stopped (the
    DUT ended) on exit. `faults`: the run's whole fault list (this side applies the CAN
    and serial ones)."""
    from hilbench.nodes.pty_port import PtyPort
    from hilbench.runner import HOTPLUG_LINK, chair_limits, fault_channels, make_nodes
    from hilbench.vcan.backend import open_can
    from hilbench.world.geometry import World

    out.mkdir(parents=True, exist_ok=True)
    channel = can_channel or "vcan0"
    clock = RealTimeClock()
    nodes = make_nodes(HARDWARE_NODES, controller, ultrasonic, limits)
    from hilbench.faults.spec import KINDS

    if any(KINDS[t["kind"]].channel == "can" for t in fault_tables(faults)):
        nodes.insert(1, HardwareFaultNode())  # after the DUT, as in the runner's order
    started: list[Node] = []
    with contextlib.ExitStack() as stack:
        can_setup = stack.enter_context(open_can(
            can_backend, [channel], existing=can_channel is not None or controller is None))
        # A run that unplugs the board gets a port that hangs up, as the runner's does.
        hotplug = any(f.get("kind") == "sonar_unplug" for f in faults)
        port = PtyPort(out / HOTPLUG_LINK if hotplug else None)
        stack.callback(port.close)
        channels = fault_channels(faults, seed)
        chair_limit = chair_limits(scenario)
        channels.configure(chair_length=scenario.chair.length,
                           chair_width=scenario.chair.width, v_max=chair_limit.v_max,
                           w_max=chair_limit.w_max, baud=baud)
        ctx = RunContext(bus=bus, run_dir=out, scenario=scenario, seed=seed,
                         can_channel=channel, can=can_setup, pty_master=port.master,
                         pty_path=port.path, port=port, baud=baud, clock=clock,
                         limits=chair_limit, world=World(scenario.obstacles),
                         faults=channels)
        can_info = {"kind": can_setup.kind, "reason": can_setup.reason,
                    "isolated": can_setup.isolated}
        try:
            for node in nodes:  # the DUT first: it is listening by t = 0
                started.append(node)
                node.start(ctx)
            yield HardwareSide(nodes, clock, can_info, channels, fault_tables(faults))
        finally:
            for node in reversed(started):
                with contextlib.suppress(Exception):
                    node.stop()


def report(side: HardwareSide) -> dict[str, Any]:
    """What the runner needs of the stopped hardware side to judge the run."""
    from hilbench.history.build import binary_sha256
    from hilbench.nodes.dut import DutNode

    nodes, clock = side.nodes, side.clock
    dut = next((n for n in nodes if isinstance(n, DutNode)), None)
    verdicts = [v.as_dict() for n in nodes if hasattr(n, "verdicts") for v in n.verdicts()]
    return {"t": 0.0, "verdicts": verdicts,
            "lateness_ms": {n: asdict(s) for n, s in clock.lateness().items()},
            "figures": {n.name: f for n in nodes if (f := n.figures())},
            "containment": dut.containment if dut is not None else {},
            "dut": dut.template if dut is not None and dut.template else "external",
            # The binary is on this host: its identity for `hilbench history` and `compare`.
            "dut_sha256": binary_sha256(dut.template if dut is not None else None),
            "can_backend": dict(side.can_info), "faults": side.fault_list,
            "fault_effects": [d.get("effects", 0) for d in side.faults.describe()]}


class RemoteDutExit:
    """The DUT's exit as the hardware side reports it on `dut/event`, for the runner's
    step loop (which ends the run 0.2 s after the exit, as in one process)."""

    def __init__(self, bus: RunBus) -> None:
        from hilbench import bus as keys

        self._event = bus.latest(keys.DUT_EVENT)

    @property
    def exited_at(self) -> float | None:
        e = self._event.get()
        return float(e["t"]) if e is not None and e.get("event") == "exited" else None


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

    def verdicts(self, faults: Sequence[Mapping[str, Any]] = ()) -> list[Verdict]:
        """The hardware side's own verdicts, or a failing one if its report never came or
        it ran other faults than the runner's `faults`."""
        if self.value is None:
            return [Verdict("bench_remote", False,
                            "BENCH_FAULT: the hardware side sent no report at the end of the "
                            "run (its DUT's limits, shutdown and CAN health are unknown)",
                            {"node": HARDWARE})]
        out = [Verdict(v["name"], bool(v["passed"]), str(v["detail"]), dict(v["data"]))
               for v in self.value.get("verdicts", [])]
        theirs, ours = self.value.get("faults", []), fault_tables(faults)
        if theirs != ours:
            out.append(Verdict("bench_remote", False,
                               f"BENCH_FAULT: the hardware side ran the faults {theirs}, the "
                               f"runner {ours}: give `hilbench node hardware` the scenario "
                               f"file and the --fault options of the run",
                               {"node": HARDWARE, "hardware": theirs, "runner": ours}))
        return out

    def merge_effects(self, series: dict[str, list[dict[str, Any]]], t: float) -> None:
        """Add the hardware side's counts of what its faults changed to the fault timeline
        the oracles read (each fault acts on one side only, so the larger count is it)."""
        from hilbench.nodes.fault_node import FAULT_EVENT

        theirs = (self.value or {}).get("fault_effects") or []
        if not theirs:
            return
        ours: list[int] = [0] * len(theirs)
        for e in series.get(FAULT_EVENT, ()):
            if e.get("event") == "effects" and len(e.get("counts", ())) == len(theirs):
                ours = [max(a, int(b)) for a, b in zip(ours, e["counts"], strict=True)]
        series.setdefault(FAULT_EVENT, []).append(
            {"t": round(t, 6), "event": "effects", "source": HARDWARE,
             "counts": [max(a, int(b)) for a, b in zip(ours, theirs, strict=True)]})

    def lateness(self) -> dict[str, dict[str, Any]]:
        """The hardware side's step lateness, its nodes named `hardware/NODE`."""
        if self.value is None:
            return {}
        return {f"{HARDWARE}/{n}": s for n, s in self.value.get("lateness_ms", {}).items()}
