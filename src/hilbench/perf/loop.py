"""`hilbench perf loop`: the closed loop's figures on a real-time run.

Runs one scenario against the reference controller and prints:
* loop latency, JOYSTICK_DEMAND on the bus -> the next MOTOR_COMMAND on the bus
  (median, p99), with the DUT's own compute (its CPU time per command) apart;
* bench-side latency: tick -> JOYSTICK_DEMAND on the bus, plus MOTOR_COMMAND on
  the bus -> in the power module's hands;
* jitter (p99 deviation from the period) of the 50 Hz CAN frames and the 20 Hz
  sensor stream;
* CPU used by the bench process per run, as a share of one core.
"""

from __future__ import annotations

import argparse
import itertools
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.runner import RunOptions, run_scenario
from hilbench.scenario import BUILTIN_DIR, load_scenario


def _pct(values: list[float]) -> str:
    if not values:
        return "n/a"
    a = np.asarray(values) * 1e3
    return f"median {np.median(a):7.3f} ms   p99 {np.percentile(a, 99):7.3f} ms   (n={len(a)})"


def _frames(bus_jsonl: Path, name: str) -> list[dict]:
    key = f"can/{name}"
    out = []
    with open(bus_jsonl, encoding="utf-8") as f:
        for line in f:
            rec = json.loads(line)
            if rec["key"] == key:
                out.append(rec["p"])
    return out


def analyse(run_dir: Path, record: dict) -> dict[str, list[float] | float | None]:
    """Latency and jitter series (seconds) from a finished run's recording."""
    bus = run_dir / "bus.jsonl"
    demands = [f["t"] for f in _frames(bus, "JOYSTICK_DEMAND")]
    commands = [f["t"] for f in _frames(bus, "MOTOR_COMMAND")]
    odometry = [f["t"] for f in _frames(bus, "ODOMETRY")]
    loop = []
    j = 0
    for t in demands:
        while j < len(commands) and commands[j] < t:
            j += 1
        if j < len(commands) and commands[j] - t < 0.02:
            loop.append(commands[j] - t)
    send = [t - round(t / 0.02) * 0.02 for t in demands]

    def jitter(ts: list[float], period: float) -> list[float]:
        return [abs(b - a - period) for a, b in itertools.pairwise(ts)]

    nodes = record["timing"]["nodes"]
    dut = nodes.get("dut", {})
    return {
        "loop": loop,
        "send": send,
        "receipt_p50_ms": (nodes.get("power_module", {}).get("receipt_latency_ms") or {}).get(
            "p50"),
        "receipt_p99_ms": (nodes.get("power_module", {}).get("receipt_latency_ms") or {}).get(
            "p99"),
        "joystick_jitter": jitter(demands, 0.02),
        "odometry_jitter": jitter(odometry, 0.02),
        "scan_jitter_p99_ms": (nodes.get("ultrasonic", {}).get("scan_jitter_ms") or {}).get(
            "p99"),
        "dut_cpu_per_command_us": (dut["cpu_s"] / len(commands) * 1e6
                                   if dut.get("cpu_s") is not None and commands else None),
        "bench_cpu_share": record["timing"]["bench_cpu_s"] / max(record["wall_s"], 1e-9),
    }


def main(args: argparse.Namespace) -> int:
    seconds = args.seconds or 20.0
    scenario = load_scenario(BUILTIN_DIR / "safety" / "ahead.toml")
    scenario = replace(scenario, duration=seconds)
    with tempfile.TemporaryDirectory(prefix="hilbench-perf-") as tmp:
        result = run_scenario(scenario, RunOptions(controller=REFERENCE_DUT, out_dir=Path(tmp)))
        record = result.as_record()
        a = analyse(Path(result.run_dir), record)
    print(f"closed loop, scenario {scenario.name}, {seconds:.0f} s real time, "
          f"CAN {record['timing']['can_backend']['kind']}")
    print(f"  loop latency JOYSTICK_DEMAND -> MOTOR_COMMAND (wire to wire): {_pct(a['loop'])}")
    cpu = a["dut_cpu_per_command_us"]
    print(f"    of which DUT compute (CPU time per command):  "
          f"{'n/a' if cpu is None else f'{cpu:.1f} us'}")
    print(f"  bench side: tick -> JOYSTICK_DEMAND on the bus:   {_pct(a['send'])}")
    print(f"  bench side: MOTOR_COMMAND on the bus -> power module: median "
          f"{a['receipt_p50_ms']} ms   p99 {a['receipt_p99_ms']} ms")
    print(f"  jitter JOYSTICK_DEMAND (50 Hz): p99 "
          f"{np.percentile(np.asarray(a['joystick_jitter']) * 1e3, 99):.3f} ms")
    if a["odometry_jitter"]:
        print(f"  jitter ODOMETRY (50 Hz):        p99 "
              f"{np.percentile(np.asarray(a['odometry_jitter']) * 1e3, 99):.3f} ms")
    print(f"  jitter sensor stream (20 Hz):   p99 {a['scan_jitter_p99_ms']} ms")
    print(f"  bench CPU: {a['bench_cpu_share'] * 100:.1f} % of one core "
          f"(target <= 25 %)")
    print("  targets: bench-side loop latency median <= 1 ms; p99 jitter <= 2 ms")
    return 0
