"""The runner: one run = one scenario + one DUT + one seed (docs/design.md#data-flow).

It owns the clock, wires the nodes to the run's own Zenoh prefix, CAN
interface and pty, steps the nodes on sim time, and judges the run. Nothing
here knows what a node does; nodes know nothing of each other but the bus.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import os
import queue
import resource
import sys
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from hilbench import bus as keys
from hilbench.bus import RunBus, run_prefix
from hilbench.clock import Clock, RealTimeClock
from hilbench.containment import DEFAULT_LIMITS, DutLimits
from hilbench.drivers.base import Limits
from hilbench.emulation import emulated_cpu
from hilbench.faults.base import Channels
from hilbench.hardware_side import HARDWARE, HARDWARE_NODES, HardwareReport, RemoteDutExit
from hilbench.interrupt import deferred
from hilbench.live.pace import Pace, paced
from hilbench.nodes.base import Node, RunContext
from hilbench.nodes.can_nodes import CanMonitorNode, JoystickNode, PowerModuleNode
from hilbench.nodes.driver_node import DriverNode
from hilbench.nodes.dut import DutNode
from hilbench.nodes.plant import PlantNode
from hilbench.nodes.pty_port import PtyPort
from hilbench.nodes.recorder import RecorderNode
from hilbench.nodes.ultrasonic import UltrasonicNode
from hilbench.nodes.world_node import WorldNode
from hilbench.oracles import Verdict, judge, metrics
from hilbench.plant.fmu import ChairModel
from hilbench.remote_watch import RemoteWatch
from hilbench.run_end import DecidedEnd
from hilbench.scenario import Scenario
from hilbench.security.zenoh_tls import runner_session_config
from hilbench.vcan.backend import open_can
from hilbench.world.geometry import World

TICK_S = 0.01
#: Step lateness beyond which a real-time run's figures cannot be trusted.
DEGRADED_P99_MS = 20.0
# A stall this long lets a 100 ms input timeout in the DUT expire through no fault of its own.
DEGRADED_MAX_MS = 60.0
#: Real-time runs ask for this much more CPU priority (as a HIL rig would run its bench);
#: the hub and the DUT inherit it. Needs root or CAP_SYS_NICE; skipped otherwise.
PRIORITY_BOOST = 10
#: After the DUT exits, keep recording this long so the aftermath is on record.
AFTER_EXIT_S = 0.2
#: A collision ends the run (the chair has crashed) after this much more recording.
AFTER_COLLISION_S = 1.0
#: In a run that unplugs the ring board, the DUT's serial port is this link in the run's
#: folder (it goes away while the board is out, as /dev/ttyACM0 does).
HOTPLUG_LINK = "ultrasonic.tty"

#: Node names, in the order they are stepped within one instant.
# What the DUT sees (CAN, serial) goes first so its timing jitters least.
# The live view (only with --live) follows the recorder, whose samples it shows.
NODE_ORDER = ("dut", "faults", "driver", "joystick", "power_module", "ultrasonic", "plant",
              "world", "can_monitor", "recorder", "live")


@dataclass
class RunOptions:
    # DUT command template (docs/contracts/dut-launch.md); None for an external DUT
    controller: str | None
    out_dir: Path
    seed: int | None = None
    can_backend: str = "auto"
    can_channel: str | None = None  # None: a private name per run
    ultrasonic: str = "emulated"
    baud: int = 230400
    zenoh_listen: Sequence[str] = ()
    zenoh_connect: Sequence[str] = ()
    remote_nodes: Sequence[str] = ()  # nodes that another process runs (`hilbench node`)
    run_id: str | None = None
    faults: Sequence[Mapping[str, Any]] = ()  # extra faults (the CLI's --fault), as tables
    fault_args: Sequence[str] = ()  # the same faults as typed, to reproduce the run
    clock: str = "realtime"  # "realtime" | "lockstep" (virtual time, src/hilbench/lockstep)
    live: Any = None  # a hilbench.live.server.LiveServer to show the run on (--live)
    pace: float | None = None  # lockstep: sim time at most this many times the wall clock
    tls_dir: Path | None = None  # mTLS + access control (src/hilbench/security)
    limits: DutLimits = DEFAULT_LIMITS  # the DUT's resource limits (hilbench.containment)


@dataclass
class RunResult:
    scenario: str
    scenario_path: str
    seed: int
    dut: str
    run_id: str
    run_dir: str
    verdicts: list[Verdict]
    metrics: dict[str, Any]
    timing: dict[str, Any]
    wall_s: float
    sim_s: float
    faults: list[dict[str, Any]] = field(default_factory=list)
    cli_faults: list[str] = field(default_factory=list)
    #: Why the run ended when it did (its duration, a collision, the DUT's exit, decided).
    ended: str = "duration reached"
    #: What the DUT's unit of processes used and what had to be killed (hilbench.containment).
    containment: dict[str, Any] = field(default_factory=dict)
    passed: bool = field(init=False)

    def __post_init__(self) -> None:
        self.passed = all(v.passed for v in self.verdicts)

    def as_record(self) -> dict[str, Any]:
        d = asdict(self)
        d["verdicts"] = [v.as_dict() for v in self.verdicts]
        return d


def make_nodes(names: Sequence[str], dut_template: str | None,
               ultrasonic: str = "emulated", limits: DutLimits = DEFAULT_LIMITS) -> list[Node]:
    """The nodes this process runs, in stepping order."""

    def ultrasonic_node() -> Node:
        if ultrasonic == "emulated":
            return UltrasonicNode()
        from hilbench.nodes.simavr_ring import SimavrRingNode, is_simavr_spec, parse_simavr_spec

        if is_simavr_spec(ultrasonic):
            return SimavrRingNode(parse_simavr_spec(ultrasonic))
        from hilbench.nodes.serial_proxy import SerialProxyNode, parse_serial_spec

        return SerialProxyNode(*parse_serial_spec(ultrasonic))

    def fault_node() -> Node:
        from hilbench.nodes.fault_node import FaultNode

        return FaultNode()

    def live_node() -> Node:
        from hilbench.live.node import LiveNode

        return LiveNode()

    factories: dict[str, Callable[[], Node]] = {
        "dut": lambda: DutNode(dut_template, limits),
        "faults": fault_node,
        "driver": DriverNode,
        "joystick": JoystickNode,
        "power_module": PowerModuleNode,
        "plant": PlantNode,
        "world": WorldNode,
        "ultrasonic": ultrasonic_node,
        "can_monitor": CanMonitorNode,
        "recorder": RecorderNode,
        "live": live_node,
    }
    return [factories[n]() for n in NODE_ORDER if n in names]


def _apply_supersedes(verdicts: list[Verdict]) -> list[Verdict]:
    """A fault oracle that finds a core failure physically unavoidable (a pop-up inside
    the stopping distance) replaces that core verdict: it is not the controller's fault."""
    excused = {v.data.get("supersedes"): v for v in verdicts
               if v.passed and v.data.get("supersedes")}
    out = []
    for v in verdicts:
        by = excused.get(v.name)
        if by is not None and not v.passed:
            v = Verdict(v.name, True, f"{v.detail} -- excused: {by.detail}",
                        {**v.data, "excused_by": by.name})
        out.append(v)
    return out


def fault_channels(specs: Sequence[Mapping[str, Any]], seed: int) -> Channels:
    """The run's fault hooks: pass-through without faults, the injector with them."""
    if not specs:
        return Channels()
    from hilbench.faults.injector import make_channels

    return make_channels(specs, seed)


def chair_limits(scenario: Scenario) -> Limits:
    """The admissible ellipse the driver models see: the FMU's defaults plus overrides."""
    defaults = ChairModel.default_parameters()
    params = {**defaults, **scenario.chair.parameters}
    return Limits(v_max=params["v_max"], w_max=params["w_max"])


def run_scenario(
    scenario: Scenario, opts: RunOptions, progress: Callable[[float], None] | None = None
) -> RunResult:
    """Run one scenario against the DUT on its clock (real time or lockstep) and judge it."""
    seed = scenario.seed if opts.seed is None else opts.seed
    run_id = opts.run_id or f"{scenario.name}-s{seed}-{uuid.uuid4().hex[:8]}"
    run_dir = opts.out_dir / "runs" / f"{scenario.name}-seed{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    channel = opts.can_channel or "vcan0"
    # Lockstep (src/hilbench/lockstep): the clock is made once the CAN namespace exists.
    lockstep = opts.clock == "lockstep"
    if opts.clock != "realtime":
        from hilbench.lockstep.seam import check_options

        check_options(opts.clock, opts.remote_nodes, opts.ultrasonic, opts.controller,
                      opts.can_backend)
    clock: Clock = RealTimeClock()
    fault_specs = [*scenario.faults, *opts.faults]
    # The hardware side (`hilbench node hardware`) runs the DUT and the nodes on its CAN
    # and serial port on its own host: this process then has neither (hardware_side.py).
    hardware = HARDWARE in opts.remote_nodes
    if hardware:
        from hilbench.hardware_side import check_faults, check_runner_options

        check_runner_options(opts.ultrasonic, opts.can_channel)
        check_faults(fault_specs)
    elsewhere = {*opts.remote_nodes, *(HARDWARE_NODES if hardware else ())}
    names = [n for n in NODE_ORDER if n not in elsewhere
             and (n != "faults" or fault_specs) and (n != "live" or opts.live is not None)]
    nodes = make_nodes(names, opts.controller, opts.ultrasonic, opts.limits)
    nice = raise_priority()
    # Python's default 5 ms GIL switch interval lets a callback thread (Zenoh, python-can)
    # hold the stepping thread back for a whole tick's worth; 1 ms keeps the schedule.
    sys.setswitchinterval(0.001)
    wall0 = time.monotonic()
    cpu0 = _cpu_now()
    with contextlib.ExitStack() as stack:
        # The run's own CAN world: a hub, or a network namespace on the kernel. Only
        # existing interfaces named with --can (or an external DUT's) are shared.
        can_setup = None if hardware else stack.enter_context(open_can(
            "userspace" if lockstep and opts.can_backend == "auto" else opts.can_backend,
            [channel], existing=opts.can_channel is not None or opts.controller is None,
            in_process_hub=lockstep))
        can_info = {"kind": "on the hardware side"} if can_setup is None else {
            "kind": can_setup.kind, "reason": can_setup.reason, "isolated": can_setup.isolated}
        # A run that unplugs the board gets a port that hangs up like a pulled USB board,
        # its path a link that goes and comes back. Lockstep counts the bytes of one pty.
        hotplug = not lockstep and any(f.get("kind") == "sonar_unplug" for f in fault_specs)
        port = PtyPort(run_dir / HOTPLUG_LINK if hotplug else None)
        stack.callback(port.close)
        master, slave, slave_path = port.master, port.slave, port.path
        session = stack.enter_context(_open_zenoh(opts, run_id))
        if lockstep:
            from hilbench.lockstep.seam import open_lockstep

            clock, bus = open_lockstep(stack, can_setup, session, run_prefix(run_id),
                                       publish=bool(opts.zenoh_listen or opts.zenoh_connect))
        else:
            bus = RunBus(session, run_prefix(run_id))
        stack.callback(bus.close)
        hardware_report = HardwareReport(bus) if hardware else None
        ctx = RunContext(bus=bus, run_dir=run_dir, scenario=scenario, seed=seed,
                         faults=fault_channels(fault_specs, seed),
                         can_channel=channel, can=can_setup, pty_master=master, baud=opts.baud,
                         pty_path=slave_path, port=port, clock=clock,
                         limits=chair_limits(scenario), world=World(scenario.obstacles),
                         live=opts.live)
        dut = next((n for n in nodes if isinstance(n, DutNode)), None)
        # The step loop ends the run after the DUT's exit, here or on the hardware side.
        dut_exit: Any = RemoteDutExit(bus) if hardware else dut
        started: list[Node] = []
        # In real time the DUT starts first: its exec and start-up overlap the bench's (the
        # FMU's loading), so it is listening by t = 0. In lockstep it starts last, once every
        # bench socket that hears it is bound: what it sends before its first wait (at
        # t = 0) would otherwise be recorded or not depending on how fast it came up.
        start_order = [n for n in nodes if n is not dut] + [dut] if lockstep and dut else nodes
        try:
            for node in start_order:
                started.append(node)  # first: a node stopped half-started still stops
                node.start(ctx)
            if lockstep:
                from hilbench.lockstep.seam import wire_serial

                wire_serial(clock, nodes, slave)
            _wait_for_remote_nodes(bus, opts.remote_nodes)
            remote = RemoteWatch(session, run_prefix(run_id), opts.remote_nodes, clock)
            stack.callback(remote.close)
            bus.put(keys.RUN_EVENT, {"t": 0.0, "event": "start", "scenario": scenario.name,
                                     "seed": seed})
            # The recording grows to 10^5-10^6 objects; a full cyclic GC pass over it
            # stalls the tick for tens of ms. Reference counting frees nearly all of it.
            gc.disable()
            try:
                sim_end, ended = _step_loop(nodes, clock, scenario, fault_specs, dut_exit,
                                            bus, progress, opts.pace)
            finally:
                gc.enable()
            remote.run_ended()
            bus.put(keys.RUN_EVENT, {"t": round(sim_end, 6), "event": "end"})
            if hardware_report is not None:  # its last CAN frames come before it
                hardware_report.wait()
            # Let the last samples of remote nodes reach the recorder.
            time.sleep(0.05 if opts.remote_nodes else 0.0)
            for node in nodes:
                if isinstance(node, RecorderNode):
                    node.step(sim_end)
        finally:
            with deferred():  # a stop signal now waits until every node (the DUT) is stopped
                for node in reversed([n for n in nodes if n in started]):
                    with contextlib.suppress(Exception):
                        node.stop()
        recorder = next(n for n in nodes if isinstance(n, RecorderNode))
        series = dict(recorder.series)
        node_figures = {n.name: f for n in nodes if n in started and (f := n.figures())}
        lockstep_figures = clock.describe()
        live_feed = next((n.feed for n in nodes if n.name == "live" and n in started), None)
    # Judge the run as it was: the scenario's faults and the command line's together.
    judged = dataclasses.replace(scenario, faults=tuple(fault_specs))
    if hardware_report is not None:  # what its CAN and serial faults changed, over there
        hardware_report.merge_effects(series, sim_end)
    verdicts = judge(series, judged)
    if fault_specs:
        from hilbench.faults.oracles import fault_verdicts

        verdicts += fault_verdicts(series, judged, fault_specs)
        verdicts = _apply_supersedes(verdicts)
    for node in started:  # the DUT's limits and shutdown, a babbling DUT on CAN
        verdicts += node.verdicts() if hasattr(node, "verdicts") else []
    verdicts += remote.verdicts()  # a remote node whose Zenoh session went away
    if hardware_report is not None:  # the DUT's limits and shutdown, its CAN, over there
        verdicts += hardware_report.verdicts(fault_specs)
    if lockstep_figures and lockstep_figures["escapes"]:
        verdicts.append(Verdict("lockstep", False,
                                f"LOCKSTEP_ESCAPE: the DUT left virtual time "
                                f"({lockstep_figures['escape_note']})", lockstep_figures))
    timing = {node: asdict(stats) for node, stats in clock.lateness().items()}
    if hardware_report is not None:
        timing.update(hardware_report.lateness())
        dut_report = hardware_report.value or {}
        node_figures[HARDWARE] = {**dut_report.get("figures", {}),
                                  "dut_sha256": dut_report.get("dut_sha256")}
        can_info = dut_report.get("can_backend", can_info)
    degraded = [n for n, s in timing.items()
                if s["p99_ms"] > DEGRADED_P99_MS or s["max_ms"] > DEGRADED_MAX_MS]
    # On an emulated CPU lateness is the emulator's, not the bench's or the DUT's: timing
    # is then not judged at all -- no verdict, neither failed nor passed.
    not_judged = None if lockstep else emulated_cpu()
    if not_judged:
        degraded = []
    if degraded:
        verdicts.append(Verdict("timing", False,
                                f"TIMING_DEGRADED: the bench fell behind real time in "
                                f"{', '.join(degraded)}", {"nodes": degraded}))
    if live_feed is not None:
        opts.live.end_run(live_feed, [{"name": v.name, "passed": v.passed, "detail": v.detail}
                                      for v in verdicts],
                          all(v.passed for v in verdicts), sim_end)
    return RunResult(
        scenario=scenario.name, scenario_path=str(scenario.path), seed=seed,
        dut=(opts.controller or "external") if hardware_report is None
        else (hardware_report.value or {}).get("dut", "on the hardware side"),
        run_id=run_id, run_dir=str(run_dir), verdicts=verdicts, metrics=metrics(series),
        timing={"clock": clock.mode, "lateness_ms": timing, "degraded": bool(degraded),
                "judged": not not_judged, **({"not_judged": not_judged} if not_judged else {}),
                "nodes": node_figures, "nice": nice, "can_backend": can_info,
                "bench_cpu_s": round(_cpu_now() - cpu0, 3),
                **({"lockstep": lockstep_figures} if lockstep else {}),
                **({"pace": opts.pace} if opts.pace is not None else {})},
        wall_s=round(time.monotonic() - wall0, 3), sim_s=round(sim_end, 3), ended=ended,
        faults=[dict(f) for f in fault_specs], cli_faults=list(opts.fault_args),
        containment=dut.containment if dut is not None else (
            (hardware_report.value or {}).get("containment", {}) if hardware_report else {}),
    )


def _open_zenoh(opts: RunOptions, run_id: str) -> zenoh.Session:
    """The run's Zenoh session; an endpoint Zenoh refuses is bad input, not a traceback."""
    try:
        return zenoh.open(runner_session_config(opts.zenoh_listen, opts.zenoh_connect,
                                                opts.tls_dir, run_id, opts.remote_nodes))
    except zenoh.ZError as exc:
        from hilbench.errors import BadInput

        why = str(exc).split(" at /")[0]
        raise BadInput(f"--zenoh-listen {list(opts.zenoh_listen)} --zenoh-connect "
                       f"{list(opts.zenoh_connect)}: Zenoh cannot open them ({why})") from None


def raise_priority() -> int:
    """Raise this process's CPU priority once (children inherit it); return the nice value."""
    current = os.nice(0)
    if current > -PRIORITY_BOOST:
        with contextlib.suppress(PermissionError, OSError):
            current = os.nice(-PRIORITY_BOOST - current)
    return current


def _cpu_now() -> float:
    """CPU seconds used by this process (all its threads), not its children."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _wait_for_remote_nodes(bus: RunBus, names: Sequence[str], timeout: float = 60.0) -> None:
    """Hold t = 0 until every node run by another process has said it is ready."""
    if not names:
        return
    ready = bus.queue("node/*/ready")
    missing = set(names)
    deadline = time.monotonic() + timeout
    while missing:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            from hilbench.errors import BadInput

            raise BadInput(f"--remote-node: {', '.join(sorted(missing))} never joined the run in "
                           f"{timeout:g} s; start each with `hilbench node NAME` and the same "
                           "--run-id, reaching this run's --zenoh-listen endpoint (with --tls: "
                           "certificates of the same lab CA)")
        try:
            _key, p = ready.get(timeout=min(remaining, 0.5))
        except queue.Empty:
            continue
        missing.discard(p.get("node"))


def _step_loop(nodes: Sequence[Node], clock: Clock, scenario: Scenario,
               fault_specs: Sequence[Mapping[str, Any]], dut: DutNode | None, bus: RunBus,
               progress: Callable[[float], None] | None,
               pace: float | None = None) -> tuple[float, str]:
    """Step every node on its period until the scenario's duration, or until the run ends
    sooner (the DUT exited, a collision, the outcome decided); returns (end time, why).
    With `pace`, sim time runs at most that many times as fast as the wall clock."""
    ticks = round(scenario.duration / TICK_S)
    world = next((n for n in nodes if isinstance(n, WorldNode)), None)
    driver = next((n for n in nodes if isinstance(n, DriverNode)), None)
    decided = DecidedEnd(scenario, fault_specs)
    decides = decided.enabled and world is not None and driver is not None
    # (node, its step, every how many ticks, settle after it?) in stepping order. Lockstep
    # settles after a node that feeds the DUT, until the DUT has taken that input.
    plan = [(n.name, n.step, max(1, round(n.period / TICK_S)), clock.settles_after(n.name))
            for n in nodes]
    note_step, put, settle = clock.note_step, bus.put, clock.settle
    wait_until = paced(clock.wait_until, Pace(pace) if pace is not None else None)
    clock.start()
    t = 0.0
    for k in range(ticks + 1):
        t = k * TICK_S
        wait_until(t)
        put(keys.CLOCK, {"t": round(t, 6)})
        for name, step, every, settles in plan:
            if k % every == 0:
                note_step(name, t)
                step(t)
                if settles:
                    settle()
        if dut is not None and dut.exited_at is not None and t >= dut.exited_at + AFTER_EXIT_S:
            return t, f"the DUT exited at t={dut.exited_at:.2f} s"
        if world is not None and world.first_collision_t is not None and (
                t >= world.first_collision_t + AFTER_COLLISION_S):
            return t, f"a collision at t={world.first_collision_t:.2f} s"
        if k % 10 == 0:
            if decides and (why := decided.check(t, driver.settled(t), world.last_state,
                                                 world.last_clearance)):
                return t, why
            if progress is not None:
                progress(t)
    return t, "duration reached"
