"""`hilbench node NAME`: run one bench node in its own process (or on another host).

The node joins a run's Zenoh bus with only the Zenoh configuration changed:
it announces itself on `node/<name>/ready`, then steps whenever the runner's
`clock` sample says its period has come round, and leaves at `run/event` end.
"""

from __future__ import annotations

import argparse
import queue
import time
from pathlib import Path

import zenoh

from hilbench import bus as keys
from hilbench.bus import RunBus, run_prefix
from hilbench.errors import BadInput
from hilbench.nodes.base import RunContext
from hilbench.remote_watch import declare_alive
from hilbench.scenario import Scenario, ScenarioError, load_scenario
from hilbench.security.certs import node_role
from hilbench.security.options import add_network_security, check_network
from hilbench.security.zenoh_tls import node_session_config

#: Nodes that need neither the run's CAN interface nor its pty, so they can live anywhere.
REMOTE_CAPABLE = ("driver", "plant", "world")
READY_EVERY_S = 0.2
TICK_S = 0.01


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("node", help="run one node of a run in this process")
    p.add_argument("name", choices=REMOTE_CAPABLE)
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
    p.set_defaults(func=cmd_node)


def node_context(bus: RunBus, out: Path, scenario: Scenario, seed: int) -> RunContext:
    """What a node away from the runner gets: the bus and the scenario, no CAN, no pty."""
    from hilbench.runner import chair_limits
    from hilbench.world.geometry import World

    return RunContext(bus=bus, run_dir=out, scenario=scenario, seed=seed,
                      limits=chair_limits(scenario), world=World(scenario.obstacles))


def cmd_node(args: argparse.Namespace) -> int:
    from hilbench.runner import make_nodes

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise BadInput(str(exc)) from None
    check_network(args, args.listen, args.connect, node_role(args.name), "--listen",
                  "--connect")
    seed = scenario.seed if args.seed is None else args.seed
    args.out.mkdir(parents=True, exist_ok=True)
    (node,) = make_nodes([args.name], None)
    every = max(1, round(node.period / TICK_S))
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
        ticks: queue.SimpleQueue[tuple[str, dict]] = bus.queue(keys.CLOCK)
        events = bus.queue(keys.RUN_EVENT)
        ctx = node_context(bus, args.out, scenario, seed)
        node.start(ctx)
        try:
            deadline = time.monotonic() + args.timeout
            started = False
            while True:
                try:
                    _key, tick = ticks.get(timeout=READY_EVERY_S)
                except queue.Empty:
                    if not started:
                        if time.monotonic() > deadline:
                            raise BadInput(f"run {args.run_id!r} did not start within "
                                           f"{args.timeout:.0f} s (check --connect)") from None
                        bus.put(f"node/{args.name}/ready", {"t": 0.0, "node": args.name})
                    if _ended(events):
                        return 0
                    continue
                started = True
                k = round(tick["t"] / TICK_S)
                if k % every == 0:
                    node.step(tick["t"])
                if _ended(events):
                    return 0
        finally:
            node.stop()
            alive.undeclare()
            bus.close()


def _ended(events: queue.SimpleQueue) -> bool:
    while not events.empty():
        _k, e = events.get()
        if e.get("event") == "end":
            return True
    return False
