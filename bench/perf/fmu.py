"""`hilbench perf fmu`: the cost of one chair-FMU doStep through fmpy vs. a bare ctypes call.

Both paths drive the same instance of the same loaded library with a 1 ms
communication step (one internal substep), so the difference is the Python
side: fmpy's FMU2Slave.doStep (method call, argument conversion, status check)
against a ctypes function pointer with fixed argtypes (the floor for any
Python caller). Also shown: bench.plant.ChairModel.do_step, which adds the
read-back of the outputs the bench needs every step. Prints figures only.
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from bench.plant.fmu import ChairModel

STEP = 0.001  # s of simulated time per doStep


def _latencies_us(call: Callable[[], None], samples: int) -> list[float]:
    """Per-call wall time in microseconds, each call timed on its own."""
    clock = time.perf_counter_ns
    out = []
    for _ in range(samples):
        start = clock()
        call()
        out.append((clock() - start) / 1000.0)
    return out


def _throughput(call: Callable[[], None], seconds: float) -> float:
    """Simulated seconds per wall second of back-to-back calls for about `seconds`."""
    batch = 2000
    steps = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(batch):
            call()
        steps += batch
        now = time.perf_counter()
        if now >= deadline:
            return steps * STEP / (now - start)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def measure(seconds: float = 1.0, fmu_path: Path | None = None) -> dict[str, dict[str, float]]:
    """Median and p99 latency (us) and simulated s per wall s for each call path."""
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

        samples = max(1000, int(20000 * seconds))
        results: dict[str, dict[str, float]] = {}
        for name, call in (("fmpy", via_fmpy), ("ctypes", via_ctypes)):
            _latencies_us(call, 2000)  # warm up caches and the branch predictor
            lat = _latencies_us(call, samples)
            results[name] = {
                "median_us": statistics.median(lat),
                "p99_us": _percentile(lat, 0.99),
                "sim_per_wall": _throughput(call, seconds),
            }
        model.state()  # resynchronise the wrapper's time after the raw calls
        lat = _latencies_us(via_wrapper, samples)
        results["ChairModel.do_step"] = {
            "median_us": statistics.median(lat),
            "p99_us": _percentile(lat, 0.99),
            "sim_per_wall": _throughput(via_wrapper, seconds),
        }
        return results
    finally:
        model.terminate()


def main(args: argparse.Namespace) -> int:
    """Print the figures; returns 0."""
    seconds = float(getattr(args, "seconds", None) or 1.0)
    results = measure(seconds)
    print(f"chair FMU doStep, {STEP * 1000:g} ms step (one internal substep), "
          f"~{seconds:g} s per measurement")
    print(f"{'path':<22}{'median us':>12}{'p99 us':>10}{'sim s / wall s':>17}")
    for name, r in results.items():
        print(f"{name:<22}{r['median_us']:>12.2f}{r['p99_us']:>10.2f}{r['sim_per_wall']:>17.0f}")
    ratio = results["fmpy"]["median_us"] / results["ctypes"]["median_us"]
    verdict = "within" if ratio <= 3.0 else "NOT within"
    print(f"fmpy / bare ctypes (median): {ratio:.2f}x ({verdict} the 3x target)")
    return 0
