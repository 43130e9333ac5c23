"""`hilbench perf drivers`: what one demand() costs per model, in a maze-sized world."""

from __future__ import annotations

import argparse
import math
import time

from hilbench.drivers.base import DriverView, Limits
from hilbench.drivers.factory import make_driver

#: The bench asks every 20 ms; the figure that matters is the share of that budget.
PERIOD_S = 0.02


def _world() -> tuple[object, ...]:
    from hilbench.world.geometry import Circle, Segment

    walls = [
        Segment(-1.0, -2.0, 21.0, -2.0, thickness=0.2),
        Segment(-1.0, 2.0, 21.0, 2.0, thickness=0.2),
        Segment(-1.0, -2.0, -1.0, 2.0, thickness=0.2),
        Segment(21.0, -2.0, 21.0, 2.0, thickness=0.2),
    ]
    cylinders = [Circle(4.0 * (i + 1), 0.0, 0.5) for i in range(4)]
    return (*walls, *cylinders)


def _specs() -> dict[str, dict]:
    slalom = [[4.0 * (i + 1), 1.2 * (-1) ** i] for i in range(4)] + [[20.0, 0.0]]
    return {
        "keypress": {"model": "keypress", "ramp": 0.2,
                     "timeline": [{"t": 0.0, "keys": "up"}, {"t": 5.0, "keys": "up+left"}]},
        "blind": {"model": "blind"},
        "naughty_child": {"model": "naughty_child"},
        "operator": {"model": "operator", "waypoints": slalom},
        "expert": {"model": "expert", "waypoints": slalom},
        "novice": {"model": "novice", "waypoints": slalom},
        "tremor(expert)": {"model": "tremor", "base": {"model": "expert", "waypoints": slalom}},
    }


def main(args: argparse.Namespace) -> int:
    """Print microseconds per demand() for every model over `args.seconds` of sim time."""
    sim_seconds = getattr(args, "seconds", None) or 60.0
    limits = Limits()
    obstacles = _world()
    print(f"{'model':<16}{'calls':>8}{'us/call':>10}{'% of 20 ms':>12}")
    for name, spec in _specs().items():
        driver = make_driver(spec, seed=1, limits=limits)
        x = y = heading = 0.0
        calls = int(sim_seconds / PERIOD_S)
        spent = 0.0
        for k in range(calls):
            view = DriverView(k * PERIOD_S, x, y, heading, 0.0, 0.0, obstacles)
            start = time.perf_counter()
            v, w = driver.demand(view)
            spent += time.perf_counter() - start
            x += v * PERIOD_S * math.cos(heading)
            y += v * PERIOD_S * math.sin(heading)
            heading += w * PERIOD_S
        per_call = spent / calls
        print(f"{name:<16}{calls:>8}{per_call * 1e6:>10.1f}{100 * per_call / PERIOD_S:>12.3f}")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=None, help="sim seconds per model")
    raise SystemExit(main(parser.parse_args()))
