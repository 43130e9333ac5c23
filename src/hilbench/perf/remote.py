"""`hilbench perf remote`: the loop latency of a node on another host, next to one process.

The loop is what a remote node adds to every tick: the runner puts `clock`, the plant node
steps the FMU and puts `plant/state`, the runner receives it. Measured twice in one call:
* one process: the plant node stepped in this process, as `hilbench run` does;
* remote: `hilbench node plant` over Zenoh mutual TLS, in a network namespace joined to
  this one by a veth pair (a simulated second host); over loopback, said so, where
  namespaces cannot be made.
Prints median and p99 of each and their ratio.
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
    """Times clock put -> the plant/state that step produced."""

    def __init__(self, bus: RunBus) -> None:
        self.sent: dict[int, float] = {}
        self.delays: list[float] = []
        self._arrived = threading.Event()
        self._lock = threading.Lock()
        bus.subscribe(keys.PLANT_STATE, self._on_state)

    def _on_state(self, _key: str, p: dict) -> None:
        now = time.perf_counter()
        k = round((p["t"] - TICK_S) / TICK_S)  # the plant publishes the state at t + period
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


def _remote(ticks: int, out: Path, tls: Path, runner: Host, node: Host) -> list[float]:
    run_id = f"perf-remote-{os.getpid()}"
    endpoint = f"tls/{runner.address}:{PORT}"
    conf = runner_session_config([endpoint], [], tls, run_id, ["plant"])
    with zenoh.open(conf) as session:
        bus = RunBus(session, run_prefix(run_id))
        ready = bus.queue("node/plant/ready")
        loop = _Loop(bus)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (str(Path(__file__).resolve().parents[2]), os.environ.get("PYTHONPATH"))
            if p))
        proc = subprocess.Popen(node.command(
            [sys.executable, "-m", "hilbench", "node", "plant", "--scenario", str(SCENARIO),
             "--run-id", run_id, "--connect", endpoint, "--tls", str(tls),
             "--out", str(out / "node"), "--timeout", "30"]),
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        try:
            try:
                ready.get(timeout=30)
            except Exception:
                proc.kill()
                raise RuntimeError(f"the remote plant node never joined: "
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
    return (f"{label:<48} median {np.median(a):7.3f} ms   p99 {np.percentile(a, 99):7.3f} ms"
            f"   ({len(a)}/{ticks} ticks answered)")


def main(args: argparse.Namespace) -> int:
    seconds = args.seconds or 10.0
    ticks = int(seconds / TICK_S)
    with tempfile.TemporaryDirectory(prefix="hb-perf-remote-") as tmp:
        out = Path(tmp)
        tls = out / "certs"
        authority = certs.make_authority(tls)
        for role in (certs.RUNNER_ROLE, certs.node_role("plant")):
            certs.issue(authority, tls, role)
        local = _one_process(ticks, out)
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
    print(f"loop latency: clock put -> plant node steps the FMU -> plant/state received "
          f"({seconds:g} s at 100 Hz each)")
    print(_fmt("one process (the plant stepped in-process)", local, ticks))
    print(_fmt(where, remote, ticks))
    print(f"remote / one process: median x{np.median(remote) / np.median(local):.1f}, "
          f"p99 x{np.percentile(remote, 99) / np.percentile(local, 99):.1f}")
    return 0
