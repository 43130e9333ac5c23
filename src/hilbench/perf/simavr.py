"""`hilbench perf simavr`: what running the ring board's firmware on simavr costs.

Prints, measured in this one call (this VM's speed varies 2x hour to hour, so compare
only figures of one call):

1. the AVR alone: `ring_simavr --serve stepped` fed instant answers for `--seconds` of
   AVR time (default 5): AVR cycles simulated per CPU second and per wall second, and
   the real-time margin (how many times 16 MHz one core gives);
2. a real-time run of the safety scenario `ahead` (cut to `--seconds`, at least 5) with
   `--ultrasonic simavr`: AVR cycles per wall second, the helper's CPU share, how often
   and how far the AVR fell behind the wall clock;
3. the same scenario in lockstep with the Python emulator and with simavr: wall time per
   10 ms step of the whole run and of the ultrasonic node's steps alone.
The scenario is cut short, so its verdicts mean nothing here and are not printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.nodes.simavr_ring import F_CPU_HZ, parse_simavr_spec
from hilbench.resources import RING_SIMAVR_PATH
from hilbench.runner import TICK_S, RunOptions, run_scenario
from hilbench.scenario import BUILTIN_DIR, load_scenario

#: The range every trigger is answered with when the AVR runs alone, micrometres.
ALONE_RANGE_UM = 1_000_000


def avr_alone(image: Path, seconds: float) -> dict[str, float]:
    """The helper stepped through `seconds` of AVR time, each trigger answered at once."""
    proc = subprocess.Popen([str(RING_SIMAVR_PATH), str(image), "--serve", "stepped"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, bufsize=0)
    assert proc.stdin is not None and proc.stdout is not None
    steps = round(seconds / TICK_S)
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall0 = time.perf_counter()
    for k in range(1, steps + 1):
        proc.stdin.write(f"A {round(k * TICK_S * F_CPU_HZ)}\n".encode())
        while True:
            line = proc.stdout.readline()
            if not line or line[:1] in (b"D", b"X"):
                break
            if line[:1] == b"T":
                proc.stdin.write(f"R {int(line.split()[1])} {ALONE_RANGE_UM}\n".encode())
    wall = time.perf_counter() - wall0
    proc.stdin.close()
    figures: dict[str, float] = {}
    for line in proc.stdout:
        if line[:1] == b"S":
            for pair in line.decode().split()[1:]:
                key, _, value = pair.partition("=")
                figures[key] = float(value)
    proc.wait()
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
    cycles = figures.get("cycles", 0.0)
    return {"avr_s": cycles / F_CPU_HZ, "wall_s": wall, "cpu_s": cpu,
            "cycles_per_cpu_s": cycles / cpu if cpu else 0.0,
            "cycles_per_wall_s": cycles / wall if wall else 0.0}


def _run(scenario: Any, out: Path, clock: str, ultrasonic: str) -> dict[str, Any]:
    wall0 = time.perf_counter()
    result = run_scenario(scenario, RunOptions(controller=REFERENCE_DUT, out_dir=out,
                                               clock=clock, ultrasonic=ultrasonic))
    wall = time.perf_counter() - wall0
    steps = max(1, round(result.sim_s / TICK_S))
    node = result.timing["nodes"].get("ultrasonic", {})
    ls = result.timing.get("lockstep") or {}
    return {"wall_s": wall, "sim_s": result.sim_s, "steps": steps,
            "passed": result.passed, "node": node,
            "ultrasonic_s": (ls.get("node_s") or {}).get("ultrasonic"),
            "degraded": result.timing.get("degraded")}


def main(args: argparse.Namespace) -> int:
    image = parse_simavr_spec("simavr")
    seconds = max(5.0, float(args.seconds or 5.0))
    alone = avr_alone(image, seconds)
    print(f"AVR alone ({alone['avr_s']:.1f} s of AVR time, stepped, answers at once):")
    print(f"  {alone['cycles_per_cpu_s'] / 1e6:7.1f} M cycles per CPU second "
          f"= {alone['cycles_per_cpu_s'] / F_CPU_HZ:.2f}x the 16 MHz core on one CPU")
    print(f"  {alone['cycles_per_wall_s'] / 1e6:7.1f} M cycles per wall second "
          f"({alone['cycles_per_wall_s'] / F_CPU_HZ:.2f}x real time on this machine now)")

    scenario = load_scenario(BUILTIN_DIR / "safety" / "ahead.toml")
    scenario = dataclasses.replace(scenario, duration=min(scenario.duration, seconds))
    with tempfile.TemporaryDirectory(prefix="perf-simavr-") as tmp:
        rt = _run(scenario, Path(tmp) / "rt", "realtime", "simavr")
        emu = _run(scenario, Path(tmp) / "emu", "lockstep", "emulated")
        avr = _run(scenario, Path(tmp) / "avr", "lockstep", "simavr")
    n = rt["node"]
    print(f"real time, safety/ahead for {rt['sim_s']:.1f} s with --ultrasonic simavr"
          f"{' (TIMING_DEGRADED: the machine was loaded)' if rt['degraded'] else ''}:")
    print(f"  {n.get('cycles_per_wall_s', 0) / 1e6:7.1f} M AVR cycles per wall second "
          f"(16.0 keeps up); the helper's CPU share {100 * (n.get('cpu_share') or 0):.0f} %")
    print(f"  AVR behind the wall clock in {n.get('late_slices', 0)} of {n.get('slices', 0)} "
          f"1 ms slices, at most {(n.get('max_lag_us') or 0) / 1e3:.1f} ms; "
          f"{n.get('answer_wait_s') or 0:.2f} s waiting for {n.get('answers_waited', 0)} "
          "range answers")
    print("lockstep, safety/ahead, per 10 ms step (wall):")
    for label, r in (("emulator", emu), ("simavr", avr)):
        us = (r["ultrasonic_s"] or 0.0) / r["steps"] * 1e6
        print(f"  {label:9s} whole run {r['wall_s'] / r['steps'] * 1e6:8.0f} us   "
              f"ultrasonic node {us:8.0f} us   ({r['sim_s'] / r['wall_s']:.1f}x real time)")
    print(f"  simavr costs {avr['wall_s'] / emu['wall_s']:.1f}x the emulator's run")
    return 0
