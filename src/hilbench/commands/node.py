"""`hilbench node NAME`: run one bench node in its own process (or on another host).

The node joins a run's Zenoh bus with only the Zenoh configuration changed:
it announces itself on `node/<name>/ready`, then steps whenever the runner's
`clock` sample says its period has come round, and leaves at `run/event` end.
`hilbench node hardware` is the DUT's side of the bench: the DUT, its CAN interface and
serial port and the nodes on them (src/hilbench/hardware_side.py).
"""

from __future__ import annotations

import argparse
import queue
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from hilbench.commands import options
from hilbench.errors import BadInput
from hilbench.nodes import HARDWARE
from hilbench.security.options import add_network_security, check_network

if TYPE_CHECKING:
    from hilbench.bus import RunBus
    from hilbench.nodes.base import Node, RunContext
    from hilbench.scenario import Scenario

#: Nodes that need neither the run's CAN interface nor its pty, so they can live anywhere.
REMOTE_CAPABLE = ("driver", "plant", "world")
#: What `hilbench node` runs: one of those, or the hardware side (the DUT and its devices).
NODE_NAMES = (*REMOTE_CAPABLE, HARDWARE)
READY_EVERY_S = 0.2
TICK_S = 0.01


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("node", help="run one node of a run in this process")
    p.add_argument("name", choices=NODE_NAMES,
                   help="a simulation node, or `hardware`: the DUT with its CAN interface, "
                        "serial port, joystick, power module and CAN monitor")
    p.add_argument("--scenario", type=Path, required=True, help="the run's scenario file")
    p.add_argument("--run-id", required=True, help="the run's id (its key prefix hil/<id>)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint of the runner, e.g. tcp/127.0.0.1:7447 (or "
                        "tls/HOST:PORT with --tls)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    add_network_security(p)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--out", type=Path, default=Path("out/node"), help="scratch folder")
    p.add_argument("--timeout", type=float, default=60.0,
                   help="give up if the run has not started after this many seconds")
    hw = p.add_argument_group("hardware only", "where the DUT runs (`hilbench node hardware`)")
    options.add_controller(hw)
    options.add_can_backend(hw)
    options.add_dut_limits(hw)
    hw.add_argument("--can", default=None, metavar="IFACE",
                    help="CAN interface name (default: vcan0 in a private namespace)")
    hw.add_argument("--ultrasonic", default="emulated",
                    metavar="emulated|simavr[:IMAGE]|serial:DEV[@BAUD]",
                    help="the ring board: the Python emulator (default), simavr, or a real "
                         "board on a serial port")
    hw.add_argument("--baud", type=int, default=230400)
    hw.add_argument("--fault", action="append", default=[], metavar="KIND:TARGET@START+DUR,k=v",
                    help="the run's --fault options, as given to `hilbench run` (this side "
                         "applies the CAN and serial ones)")
    p.set_defaults(func=cmd_node)


def node_context(bus: RunBus, out: Path, scenario: Scenario, seed: int) -> RunContext:
    """What a node away from the runner gets: the bus and the scenario, no CAN, no pty."""
    from hilbench.nodes.base import RunContext
    from hilbench.runner import chair_limits
    from hilbench.world.geometry import World

    return RunContext(bus=bus, run_dir=out, scenario=scenario, seed=seed,
                      limits=chair_limits(scenario), world=World(scenario.obstacles))


def cmd_node(args: argparse.Namespace) -> int:
    import zenoh

    from hilbench.bus import RunBus, run_prefix
    from hilbench.remote_watch import declare_alive
    from hilbench.scenario import ScenarioError, load_scenario
    from hilbench.security.roles import node_role
    from hilbench.security.zenoh_tls import node_session_config

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise BadInput(str(exc)) from None
    check_network(args, args.listen, args.connect, node_role(args.name), "--listen",
                  "--connect")
    seed = scenario.seed if args.seed is None else args.seed
    if args.name == HARDWARE:
        _check_hardware(args, scenario)
    args.out.mkdir(parents=True, exist_ok=True)
    conf = node_session_config(args.listen, args.connect, args.tls, args.run_id, args.name,
                               wait_s=args.timeout)
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        raise BadInput(f"--connect {' '.join(args.connect)}: no runner reached within "
                       f"{args.timeout:.0f} s ({str(exc).split(' at ')[0]}); is `hilbench run "
                       f"--zenoh-listen` up, and with --tls are both certificates of the same "
                       f"lab and in date?") from None
    with session:
        bus = RunBus(session, run_prefix(args.run_id))
        # Lives as long as this session: the runner sees this node leave (remote_watch.py).
        alive = declare_alive(session, run_prefix(args.run_id), args.name)
        try:
            if args.name == HARDWARE:
                return _run_hardware(args, bus, scenario, seed)
            from hilbench.runner import make_nodes

            (node,) = make_nodes([args.name], None)
            node.start(node_context(bus, args.out, scenario, seed))
            try:
                return _follow_clock(args, bus, [node])
            finally:
                node.stop()
        finally:
            alive.undeclare()
            bus.close()


def _check_hardware(args: argparse.Namespace, scenario: Scenario) -> None:
    """What `hilbench run` checks of the DUT's options, for the hardware side."""
    from hilbench.commands.run import _check_ultrasonic
    from hilbench.faults.spec import FaultSpecError, validate_specs
    from hilbench.hardware_side import check_faults
    from hilbench.nodes.dut import DutCommandError, render_command

    options.check_baud(args.baud)
    options.check_can_name(args.can)
    _check_ultrasonic(args.ultrasonic)
    from hilbench.faults.spec import parse_fault_arg

    try:
        validate_specs(list(scenario.faults), "faults")
    except FaultSpecError as exc:
        raise BadInput(f"{scenario.path}: {exc}") from None
    try:
        extra = [parse_fault_arg(text) for text in args.fault]
        validate_specs(extra, "--fault")
    except FaultSpecError as exc:
        raise BadInput(str(exc)) from None
    args.faults = [*scenario.faults, *extra]
    check_faults(args.faults)
    if args.controller != "external":
        try:
            render_command(args.controller, "vcan0", "/dev/null", args.baud)
        except DutCommandError as exc:
            raise BadInput(str(exc)) from None
    args.limits = options.dut_limits(args)


def _run_hardware(args: argparse.Namespace, bus: RunBus, scenario: Scenario,
                  seed: int) -> int:
    """The DUT's side: its nodes on their own CAN and pty, stepped on the runner's clock;
    once they are stopped, their verdicts and figures go to the runner."""
    from hilbench.hardware_side import REPORT_KEY, hardware_nodes, report
    from hilbench.runner import raise_priority

    raise_priority()  # as the runner does: the DUT and the CAN hub inherit it
    controller = None if args.controller == "external" else args.controller
    with hardware_nodes(bus, args.out, scenario, seed, controller, args.can_backend,
                        args.can, args.ultrasonic, args.baud, args.limits,
                        args.faults) as side:
        code = _follow_clock(args, bus, side.nodes, side.clock.note_step, side.clock.start)
    bus.put(REPORT_KEY, report(side))
    time.sleep(0.2)  # let the report leave before the session closes
    return code


def _follow_clock(args: argparse.Namespace, bus: RunBus, nodes: Sequence[Node],
                  note_step: Callable[[str, float], None] | None = None,
                  at_zero: Callable[[], None] | None = None) -> int:
    """Say ready until the run starts, then step `nodes` on the runner's clock samples
    (each on its period, in order) until the run's end event; returns the exit code."""
    from hilbench import bus as keys

    # One inbox for the clock and the run's events, in the order they were sent: the end
    # is seen at once, not after the next tick's wait (the DUT's inputs stop with the ticks,
    # and its 100 ms timeouts would be on record if this side stayed on the bus).
    inbox: queue.SimpleQueue[tuple[str, dict]] = queue.SimpleQueue()
    for suffix in (keys.CLOCK, keys.RUN_EVENT):
        bus.subscribe(suffix, lambda key, p: inbox.put((key, p)))
    plan = [(n.name, n.step, max(1, round(n.period / TICK_S))) for n in nodes]
    ready = f"node/{args.name}/ready"
    deadline = time.monotonic() + args.timeout
    started = False
    while True:
        try:
            key, sample = inbox.get(timeout=READY_EVERY_S)
        except queue.Empty:
            if time.monotonic() > deadline:
                if started:
                    raise BadInput(f"run {args.run_id!r}: no clock from the runner for "
                                   f"{args.timeout:.0f} s (its process or host gone?)") from None
                raise BadInput(f"run {args.run_id!r} did not start within "
                               f"{args.timeout:.0f} s (check --connect)") from None
            if not started:
                bus.put(ready, {"t": 0.0, "node": args.name})
            continue
        deadline = time.monotonic() + args.timeout
        if key != keys.CLOCK:
            if sample.get("event") == "end":
                return 0
            continue
        t = sample["t"]
        if not started and at_zero is not None:
            at_zero()  # this host's clock: t = 0 is when the runner's t = 0 arrived
        started = True
        k = round(t / TICK_S)
        for name, step, every in plan:
            if k % every == 0:
                if note_step is not None:
                    note_step(name, t)
                step(t)
