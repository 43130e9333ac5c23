"""`hilbench perf remote`: the loop latency of a node on another host, next to one process.

The loop is what a remote node adds to every tick: the runner puts `clock`, the plant node
steps the FMU and puts `plant/state`, the runner receives it. Measured twice in one call:
* one process: the plant node stepped in this process, as `hilbench run` does;
* remote: `hilbench node plant` over Zenoh mutual TLS, in a network namespace joined to
  this one by a veth pair (a simulated second host); over loopback, said so, where
  namespaces cannot be made.
Then the same for the hardware side (`hilbench node hardware`: the DUT, its CAN and pty,
joystick, power module, CAN monitor, sonar): the runner puts `clock`, the DUT's host steps
its nodes and the power module puts `plant/cmd` (the DUT's latest MOTOR_COMMAND), the
runner receives it. In a split run both the simulation's samples going to the DUT and
its commands coming back take this path once per tick, on top of the one-process loop.
Prints median and p99 of each and their ratios.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import zenoh

from hilbench import bus as keys
from hilbench.bus import RunBus, run_prefix
from hilbench.netns import Host, NetnsUnavailable, linked_hosts
from hilbench.scenario import BUILTIN_DIR, load_scenario
from hilbench.security import certs
from hilbench.security.zenoh_tls import runner_session_config

TICK_S = 0.01
PORT = 7461
SCENARIO = BUILTIN_DIR / "basic" / "open_space.toml"


class _Loop:
    """Times clock put -> the sample (`key`) that tick's step produced."""

    def __init__(self, bus: RunBus, key: str = keys.PLANT_STATE, ahead: int = 1) -> None:
        self.sent: dict[int, float] = {}
        self.delays: list[float] = []
        self._arrived = threading.Event()
        self._lock = threading.Lock()
        self.ahead = ahead  # ticks the sample's t is ahead of its step's
        bus.subscribe(key, self._on_state)

    def _on_state(self, _key: str, p: dict) -> None:
        now = time.perf_counter()
        # The plant publishes the state at t + period (ahead 1); the power module at t.
        k = round(p["t"] / TICK_S) - self.ahead
        with self._lock:
            t0 = self.sent.pop(k, None)
        if t0 is not None:
            self.delays.append(now - t0)
            self._arrived.set()

    def tick(self, bus: RunBus, k: int, step: Callable[[float], None] | None) -> None:
        self._arrived.clear()
        with self._lock:
            self.sent[k] = time.perf_counter()
        bus.put(keys.CLOCK, {"t": round(k * TICK_S, 6)})
        if step is not None:
            step(k * TICK_S)
        self._arrived.wait(0.5)


def _run_ticks(bus: RunBus, loop: _Loop, ticks: int,
               step: Callable[[float], None] | None) -> None:
    next_t = time.perf_counter()
    for k in range(ticks):
        loop.tick(bus, k, step)
        next_t += TICK_S
        delay = next_t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)


def _one_process(ticks: int, out: Path) -> list[float]:
    from hilbench.commands.node import node_context
    from hilbench.runner import make_nodes

    scenario = load_scenario(SCENARIO)
    with zenoh.open(runner_session_config([], [], None, "perf-local", ())) as session:
        bus = RunBus(session, run_prefix("perf-local"))
        loop = _Loop(bus)
        (plant,) = make_nodes(["plant"], None)
        plant.start(node_context(bus, out, scenario, scenario.seed))
        try:
            _run_ticks(bus, loop, ticks, plant.step)
        finally:
            plant.stop()
            bus.close()
    return loop.delays


def _one_process_hardware(ticks: int, out: Path) -> list[float]:
    from hilbench.hardware_side import hardware_nodes
    from hilbench.nodes.dut import REFERENCE_DUT

    scenario = load_scenario(SCENARIO)
    with zenoh.open(runner_session_config([], [], None, "perf-hw", ())) as session:
        bus = RunBus(session, run_prefix("perf-hw"))
        loop = _Loop(bus, keys.PLANT_CMD, ahead=0)
        with hardware_nodes(bus, out / "hardware", scenario, scenario.seed,
                            REFERENCE_DUT) as side:
            plan = [(n.step, max(1, round(n.period / TICK_S))) for n in side.nodes]
            k_now = [0]

            def step(t: float) -> None:
                k = k_now[0]
                for node_step, every in plan:
                    if k % every == 0:
                        node_step(t)
                k_now[0] += 1

            side.clock.start()
            _run_ticks(bus, loop, ticks, step)
        bus.close()
    return loop.delays


def _remote(ticks: int, out: Path, tls: Path, runner: Host, node: Host,
            name: str = "plant") -> list[float]:
    run_id = f"perf-remote-{name}-{os.getpid()}"
    endpoint = f"tls/{runner.address}:{PORT}"
    conf = runner_session_config([endpoint], [], tls, run_id, [name])
    with zenoh.open(conf) as session:
        bus = RunBus(session, run_prefix(run_id))
        ready = bus.queue(f"node/{name}/ready")
        loop = _Loop(bus) if name == "plant" else _Loop(bus, keys.PLANT_CMD, ahead=0)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (str(Path(__file__).resolve().parents[2]), os.environ.get("PYTHONPATH"))
            if p))
        proc = subprocess.Popen(node.command(
            [sys.executable, "-m", "hilbench", "node", name, "--scenario", str(SCENARIO),
             "--run-id", run_id, "--connect", endpoint, "--tls", str(tls),
             "--out", str(out / f"node-{name}"), "--timeout", "30"]),
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        try:
            try:
                ready.get(timeout=30)
            except Exception:
                proc.kill()
                raise RuntimeError(f"the remote {name} node never joined: "
                                   f"{proc.communicate()[1][-500:]}") from None
            _run_ticks(bus, loop, ticks, None)
            bus.put(keys.RUN_EVENT, {"t": ticks * TICK_S, "event": "end"})
            proc.wait(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            bus.close()
    return loop.delays


def _fmt(label: str, delays: list[float], ticks: int) -> str:
    a = np.asarray(delays) * 1e3
    return (f"{label:<56} median {np.median(a):7.3f} ms   p99 {np.percentile(a, 99):7.3f} ms"
            f"   ({len(a)}/{ticks} ticks answered)")


def main(args: argparse.Namespace) -> int:
    seconds = args.seconds or 10.0
    ticks = int(seconds / TICK_S)
    with tempfile.TemporaryDirectory(prefix="hb-perf-remote-") as tmp:
        out = Path(tmp)
        tls = out / "certs"
        authority = certs.make_authority(tls)
        for role in (certs.RUNNER_ROLE, certs.node_role("plant"), certs.node_role("hardware")):
            certs.issue(authority, tls, role)
        local = _one_process(ticks, out)
        local_hw = _one_process_hardware(ticks, out)
        with contextlib.ExitStack() as stack:
            try:
                runner, node = stack.enter_context(
                    linked_hosts(f"p{os.getpid() % 100000}", 250, a_netns=False))
                where = f"remote, mTLS, namespace {node.netns} over veth"
            except NetnsUnavailable as exc:
                print(f"network namespaces unavailable ({exc}); the remote node runs over "
                      f"loopback instead")
                runner, node = Host(None, "127.0.0.1"), Host(None, "127.0.0.1")
                where = "remote, mTLS, another process over loopback"
            remote = _remote(ticks, out, tls, runner, node)
            remote_hw = _remote(ticks, out, tls, runner, node, "hardware")
    print(f"loop latency: clock put -> plant node steps the FMU -> plant/state received "
          f"({seconds:g} s at 100 Hz each)")
    print(_fmt("one process (the plant stepped in-process)", local, ticks))
    print(_fmt(where, remote, ticks))
    print(f"remote / one process: median x{np.median(remote) / np.median(local):.1f}, "
          f"p99 x{np.percentile(remote, 99) / np.percentile(local, 99):.1f}")
    print(f"hardware side: clock put -> the DUT's host steps the DUT, joystick, power module, "
          f"sonar and CAN monitor -> plant/cmd received ({seconds:g} s at 100 Hz each)")
    print(_fmt("one process (the hardware nodes stepped in-process)", local_hw, ticks))
    print(_fmt(where.replace("remote,", "remote hardware,"), remote_hw, ticks))
    print(f"remote hardware / one process: median "
          f"x{np.median(remote_hw) / np.median(local_hw):.1f}, p99 "
          f"x{np.percentile(remote_hw, 99) / np.percentile(local_hw, 99):.1f}; added per "
          f"tick: median {(np.median(remote_hw) - np.median(local_hw)) * 1e3:.3f} ms (the "
          f"DUT's 100 ms input timeouts hold while this stays small)")
    return 0
