"""`hilbench perf fmu`: the cost of one chair-FMU doStep through fmpy vs. a bare ctypes call.

Both paths drive the same instance of the same loaded library with a 1 ms
communication step (one internal substep), so the difference is the Python
side: fmpy's FMU2Slave.doStep (method call, argument conversion, status check)
against a ctypes function pointer with fixed argtypes (the floor for any
Python caller). Also shown: hilbench.plant.ChairModel.do_step, which adds the
read-back of the outputs the bench needs every step. Prints figures only.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from hilbench.plant.fmu import ChairModel

STEP = 0.001  # s of simulated time per doStep


def _interleaved(paths: dict[str, Callable[[], None]], seconds: float) -> dict[str, dict]:
    """Per-call latencies and back-to-back throughput for each path, measured in alternating
    rounds so that load from other processes falls on every path alike."""
    clock = time.perf_counter_ns
    latencies: dict[str, list[float]] = {name: [] for name in paths}
    steps = dict.fromkeys(paths, 0)
    busy_ns = dict.fromkeys(paths, 0)
    cpu_ns = dict.fromkeys(paths, 0)
    batch = 1000
    deadline = time.perf_counter() + seconds * len(paths)
    for call in paths.values():  # warm up caches and the branch predictor
        for _ in range(batch):
            call()
    while time.perf_counter() < deadline:
        for name, call in paths.items():
            out = latencies[name]
            for _ in range(batch):  # each call timed on its own
                start = clock()
                call()
                out.append((clock() - start) / 1000.0)
            start, cpu_start = clock(), time.thread_time_ns()
            for _ in range(batch):  # back to back, for throughput
                call()
            busy_ns[name] += clock() - start
            cpu_ns[name] += time.thread_time_ns() - cpu_start
            steps[name] += batch
    return {
        name: {
            "median_us": statistics.median(latencies[name]),
            "p99_us": _percentile(latencies[name], 0.99),
            "sim_per_wall": steps[name] * STEP / (busy_ns[name] / 1e9),
            "sim_per_cpu": steps[name] * STEP / (max(cpu_ns[name], 1) / 1e9),
        }
        for name in paths
    }


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def measure(seconds: float = 1.0, fmu_path: Path | None = None) -> dict[str, dict[str, float]]:
    """Median and p99 latency (us), simulated s per wall s and per CPU s for each call path."""
    model = ChairModel(fmu_path, instance_name="perf")
    try:
        model.set_inputs(0.4, 0.3)
        slave = model.slave
        library = ctypes.CDLL(slave.dll._name)  # same handle: dlopen of a loaded library
        bare_do_step = library.fmi2DoStep
        bare_do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        bare_do_step.restype = ctypes.c_int
        component = slave.component
        clock = {"t": model.time}

        def via_fmpy() -> None:
            slave.doStep(clock["t"], STEP)
            clock["t"] += STEP

        def via_ctypes() -> None:
            if bare_do_step(component, clock["t"], STEP, 1) != 0:
                raise RuntimeError("fmi2DoStep failed in the benchmark")
            clock["t"] += STEP

        def via_wrapper() -> None:
            model.do_step(STEP)

        results = _interleaved({"fmpy": via_fmpy, "ctypes": via_ctypes}, seconds)
        model.state()  # resynchronise the wrapper's time after the raw calls
        results.update(_interleaved({"ChairModel.do_step": via_wrapper}, seconds))
        return results
    finally:
        model.terminate()


def main(args: argparse.Namespace) -> int:
    """Print the figures; returns 0."""
    seconds = float(getattr(args, "seconds", None) or 1.0)
    results = measure(seconds)
    load = os.getloadavg()[0]
    print(f"chair FMU doStep, {STEP * 1000:g} ms step (one internal substep), "
          f"~{seconds:g} s per path, load average {load:.1f} on {os.cpu_count()} CPUs")
    print(f"{'path':<22}{'median us':>12}{'p99 us':>10}{'sim s / wall s':>17}"
          f"{'sim s / CPU s':>16}")
    for name, r in results.items():
        print(f"{name:<22}{r['median_us']:>12.2f}{r['p99_us']:>10.2f}{r['sim_per_wall']:>17.0f}"
              f"{r['sim_per_cpu']:>16.0f}")
    print("(wall includes time this process waited for a CPU; CPU time does not)")
    ratio = results["fmpy"]["median_us"] / results["ctypes"]["median_us"]
    verdict = "within" if ratio <= 3.0 else "NOT within"
    print(f"fmpy / bare ctypes (median): {ratio:.2f}x ({verdict} the 3x target)")
    return 0
