"""`hilbench perf live`: what the live view costs a lockstep run, and what it delivers.

The maze's first trial on virtual time against the reference controller, `--repeat`
times in each of three set-ups, interleaved (this VM's speed drifts, so each round runs
all three back to back, each round starting with the next one): without `--live`; with
the live server and no client; with one client subscribed to every channel
(hilbench.live.client in a process of its own, as Foxglove would be). Prints the wall
time and speed-up of each (fastest and median), the ratios to the run without `--live`,
the bench process's CPU seconds (all its threads: the stepping thread, the converter, the
SDK's server; medians), which a loaded machine blurs less than wall time, and how many
messages a second reached the client.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import hilbench
from hilbench.live.server import LiveServer
from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.runner import RunOptions, run_scenario
from hilbench.scenario import BUILTIN_DIR, load_scenario

SETUPS = ("without --live", "--live, no client", "--live, one client (all channels)")
#: How long the client may take to connect and subscribe before the run starts.
SUBSCRIBE_TIMEOUT_S = 30.0


#: What the live view itself spent in runs without a client: its node's steps (wall, in
#: the stepping thread) and its converter thread's CPU.
_idle_costs: list[tuple[float, float]] = []


def _run(path: Path, out: Path, live: LiveServer | None) -> tuple[float, float, float, bool]:
    """(wall seconds of the run, the bench process's CPU seconds, sim seconds, passed)."""
    scenario = load_scenario(path)
    converter0 = live.converter_cpu_s if live is not None else 0.0
    t0 = time.perf_counter()
    result = run_scenario(scenario, RunOptions(controller=REFERENCE_DUT, out_dir=out,
                                               clock="lockstep", live=live))
    wall = time.perf_counter() - t0
    if live is not None and not live.subscribed_topics():
        time.sleep(0.6)  # the converter's CPU clock is read each time it wakes (<= 0.5 s)
        node_s = result.timing["lockstep"]["node_s"].get("live", 0.0)
        _idle_costs.append((node_s, live.converter_cpu_s - converter0))
    return wall, result.timing["bench_cpu_s"], result.sim_s, result.passed


def _watched_run(path: Path, out: Path) -> dict[str, Any]:
    """One run with a client process subscribed to everything: wall, sim, what it got."""
    server = LiveServer(port=0)
    # This very package in the client's interpreter, wherever it was imported from.
    here = str(Path(hilbench.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (here, os.environ.get("PYTHONPATH")) if p)}
    client = subprocess.Popen([sys.executable, "-m", "hilbench.live.client", server.url],
                              stdout=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + SUBSCRIBE_TIMEOUT_S
        # Every channel subscribed (the client asks for all in one message per
        # advertisement); a moment more for the last subscriptions to register.
        while len(server.subscribed_topics()) < server.channel_count():
            if time.monotonic() > deadline or client.poll() is not None:
                raise RuntimeError("the live client did not subscribe; see its output")
            time.sleep(0.02)
        wall, cpu, sim, passed = _run(path, out, server)
        delivered = server.delivered
    finally:
        server.close()
        stdout, _ = client.communicate(timeout=60)
    summary = json.loads(stdout.strip().splitlines()[-1])
    return {"wall": wall, "cpu": cpu, "sim": sim, "passed": passed, "client": summary,
            "logged": delivered}


def main(args: argparse.Namespace) -> int:
    """Print the three set-ups' figures; exit 1 if a run failed (its figures mean little)."""
    path = sorted((BUILTIN_DIR / "maze").glob("*.toml"))[0]
    repeat = getattr(args, "repeat", 1)
    walls: dict[str, list[float]] = {s: [] for s in SETUPS}
    cpus: dict[str, list[float]] = {s: [] for s in SETUPS}
    sim = 0.0
    ok = True
    watched: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="perf-live-") as tmp:
        out = Path(tmp)
        for k in range(repeat):
            # Each round starts with another set-up: a run right after another one pays
            # for its predecessor's leftovers (exiting processes, the page cache).
            for setup in SETUPS[k % 3:] + SETUPS[:k % 3]:
                if setup == SETUPS[0]:
                    wall, cpu, sim, passed = _run(path, out, None)
                elif setup == SETUPS[1]:
                    with LiveServer(port=0) as server:
                        wall, cpu, sim, passed = _run(path, out, server)
                else:
                    w = _watched_run(path, out)
                    wall, cpu, sim, passed = w["wall"], w["cpu"], w["sim"], w["passed"]
                    watched.append(w)
                walls[setup].append(wall)
                cpus[setup].append(cpu)
                ok &= passed
            print(f"round {k + 1}/{repeat}: " + ", ".join(
                f"{s} {walls[s][-1]:.2f} s" for s in SETUPS), flush=True)
    base = min(walls[SETUPS[0]])
    base_median = statistics.median(walls[SETUPS[0]])
    print(f"{path.parent.name}/{path.name} in lockstep, {sim:.1f} simulated s, best of "
          f"{repeat} (median):")
    base_cpu = statistics.median(cpus[SETUPS[0]])
    for s in SETUPS:
        best, median = min(walls[s]), statistics.median(walls[s])
        cpu = statistics.median(cpus[s])
        print(f"  {s:<34} wall {best:5.2f} s ({median:5.2f})  {sim / best:5.1f}x real time "
              f"({sim / median:5.1f}x)  x{best / base:5.3f} the wall time without --live "
              f"(x{median / base_median:5.3f}); bench CPU {cpu:5.2f} s "
              f"(x{cpu / base_cpu:5.3f})", flush=True)
    node_s, converter_s = (statistics.median(x) for x in zip(*_idle_costs, strict=True))
    print(f"  --live without a client spent {node_s * 1e3:.1f} ms in its node's steps and "
          f"{converter_s * 1e3:.1f} ms of converter CPU in the run (medians): "
          f"{(node_s + converter_s) / base * 100:.2f}% of the run's best wall time")
    best_watch = min(watched, key=lambda w: w["wall"])
    c = best_watch["client"]
    print(f"  delivered to the client: {c['messages']} messages ({c['bytes'] / 1e6:.1f} MB) "
          f"in {best_watch['wall']:.2f} s of run = {c['messages'] / best_watch['wall']:.0f} "
          f"messages/s ({c['messages_per_s']:.0f}/s while they came; the server logged "
          f"{best_watch['logged']}; {c['channels']} channels, subprotocol {c['subprotocol']})")
    # What watching costs the bench process per message, and so at --pace 1 (a person
    # watching in real time), where every sample goes out.
    extra_cpu = statistics.median(cpus[SETUPS[2]]) - base_cpu
    per_message = extra_cpu / max(c["messages"], 1)
    per_sim_s = c["messages"] / max(sim, 1e-9)
    print(f"  the bench's extra CPU with the client: {extra_cpu:.2f} s = "
          f"{per_message * 1e6:.0f} us a message; at --pace 1 ({per_sim_s:.0f} messages a "
          f"sim second) that is {per_message * per_sim_s * 100:.1f}% of one core")
    return 0 if ok else 1
