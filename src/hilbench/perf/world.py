"""`hilbench perf world`: the cost of the world model's calls (prints figures only).

The world node calls ``World.clearance`` every 10 ms and the ultrasonic node
``SonarRing.scan`` every 50 ms; this measures both (and the fan-of-rays
variant, clearance while colliding, which takes the exact slow path, and a
walking person moved before every clearance) on random mixed worlds of
several sizes, and what share of one core they would take at those rates.
The C kernels' numpy reference (``World.reference_clearance``,
``SonarRing.reference_scan_with_sources``) is timed beside them, back to back.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np

from hilbench.world.geometry import Circle, Obstacle, Polygon, Segment, World, chair_outline
from hilbench.world.sonar import SonarRing

SIZES = (5, 20, 50, 100)
CLEARANCE_HZ = 100.0
SCAN_HZ = 20.0


def mixed_world(count: int, seed: int = 0) -> World:
    """Circles, walls (thin and thick) and polygons scattered over 10 m x 10 m."""
    rng = np.random.default_rng(seed)
    obstacles: list[Obstacle] = []
    for k in range(count):
        cx, cy = rng.uniform(-5.0, 5.0, 2)
        kind = k % 4
        if kind == 0:
            obstacles.append(Circle(cx, cy, rng.uniform(0.05, 0.4)))
        elif kind == 1:
            angle, half = rng.uniform(0, math.pi), rng.uniform(0.5, 2.0)
            obstacles.append(Segment(cx - half * math.cos(angle), cy - half * math.sin(angle),
                                     cx + half * math.cos(angle), cy + half * math.sin(angle),
                                     thickness=0.1 if k % 8 == 1 else 0.0))
        else:
            sides = 4 if kind == 2 else 6
            radius = rng.uniform(0.2, 0.6)
            obstacles.append(Polygon(tuple(
                (cx + radius * math.cos(2 * math.pi * i / sides),
                 cy + radius * math.sin(2 * math.pi * i / sides)) for i in range(sides)
            )))
    return World(obstacles)


def _time_calls(
    call: Callable[[int], object], budget_s: float, min_calls: int = 200
) -> tuple[np.ndarray, np.ndarray]:
    """Per-call wall and thread-CPU times (s) of call(i) for about budget_s.

    CPU time leaves out the waits when other processes hold the cores, which
    dominate the wall-clock tail on a busy machine.
    """
    wall, cpu = [], []
    deadline = time.perf_counter() + budget_s
    i = 0
    while i < min_calls or time.perf_counter() < deadline:
        t0, c0 = time.perf_counter(), time.thread_time()
        call(i)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
        i += 1
    return np.asarray(wall), np.asarray(cpu)


def _row(label: str, count: int, times: tuple[np.ndarray, np.ndarray], rate_hz: float) -> str:
    wall, cpu = times[0] * 1e6, times[1] * 1e6
    share = 100.0 * np.median(times[1]) * rate_hz
    return (f"{label:<24} {count:>4}  wall median {np.median(wall):7.1f} p99 "
            f"{np.percentile(wall, 99):7.1f} us   cpu median {np.median(cpu):7.1f} p99 "
            f"{np.percentile(cpu, 99):7.1f} us   {share:5.2f} % core at {rate_hz:.0f} Hz")


def main(args: argparse.Namespace) -> int:
    """Print the per-call cost of clearance, collides and scan for several world sizes."""
    total = args.seconds if getattr(args, "seconds", None) else 8.0
    budget = total / (len(SIZES) * 8)
    rng = np.random.default_rng(1)
    poses = [(rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-math.pi, math.pi))
             for _ in range(256)]
    exact, fan = SonarRing(), SonarRing(method="rays")
    print("world model cost per call (12-sensor ring, 1.10 x 0.66 m chair; random poses)")
    for count in SIZES:
        world = mixed_world(count)
        outlines = [chair_outline(*p) for p in poses]
        apart = [o for o in outlines if not world.collides(o)] or outlines
        touching = [o for o in outlines if world.collides(o)]

        def pose(i: int) -> tuple[float, float, float]:
            return poses[i % len(poses)]

        print(_row("clearance (apart)", count,
                   _time_calls(lambda i, w=world, a=apart: w.clearance(a[i % len(a)]), budget),
                   CLEARANCE_HZ))
        print(_row("  numpy reference", count,
                   _time_calls(lambda i, w=world, a=apart: w.reference_clearance(a[i % len(a)]),
                               budget), CLEARANCE_HZ))
        if touching:
            print(_row("clearance (colliding)", count,
                       _time_calls(lambda i, w=world, t=touching: w.clearance(t[i % len(t)]),
                                   budget), CLEARANCE_HZ))
        walker = world.add(Circle(0.0, 0.0, 0.25, name="walker"))

        def walk(i: int, w: World = world, k: int = walker, a: list = apart) -> None:
            w.move(k, Circle(-4.0 + 0.001 * (i % 8000), 0.0, 0.25, name="walker"))
            w.clearance(a[i % len(a)])

        print(_row("move walker + clearance", count, _time_calls(walk, budget), CLEARANCE_HZ))
        world.remove(walker)
        print(_row("collides", count,
                   _time_calls(lambda i, w=world, o=outlines: w.collides(o[i % len(o)]), budget),
                   CLEARANCE_HZ))
        print(_row("scan exact", count,
                   _time_calls(lambda i, w=world: exact.scan(w, *pose(i)), budget), SCAN_HZ))
        print(_row("  numpy reference", count,
                   _time_calls(lambda i, w=world: exact.reference_scan_with_sources(w, *pose(i)),
                               budget), SCAN_HZ))
        print(_row("scan rays (9 per beam)", count,
                   _time_calls(lambda i, w=world: fan.scan(w, *pose(i)), budget), SCAN_HZ))
    return 0
