"""The manoeuvrability maze (paper V-B): its geometry, its route, and a run to the goal."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
from pathlib import Path

import pytest
from support import HILBENCH, REPO_ROOT

from hilbench.scenario import BUILTIN_DIR, load_scenario
from hilbench.world.geometry import Circle, Segment, World, chair_outline

MAZE = BUILTIN_DIR / "maze"
TRIALS = [MAZE / f"trial{i}.toml" for i in (1, 2, 3)]


def _route(path: Path) -> list[tuple[float, float]]:
    s = load_scenario(path)
    return [(s.chair.x, s.chair.y), *map(tuple, s.driver["waypoints"])]


def _densify(route: list[tuple[float, float]], step: float = 0.05) -> list[tuple[float, float]]:
    out = []
    for (ax, ay), (bx, by) in itertools.pairwise(route):
        n = max(1, math.ceil(math.hypot(bx - ax, by - ay) / step))
        out += [(ax + (bx - ax) * k / n, ay + (by - ay) * k / n) for k in range(n)]
    return [*out, route[-1]]


@pytest.mark.parametrize("path", TRIALS, ids=lambda p: p.stem)
def test_the_maze_is_the_papers_walls_and_four_half_metre_cylinders(path: Path) -> None:
    s = load_scenario(path)
    cylinders = [o for o in s.obstacles if isinstance(o, Circle)]
    walls = [o for o in s.obstacles if isinstance(o, Segment)]
    assert len(cylinders) == 4 and all(c.radius == 0.5 for c in cylinders)
    assert len(walls) == 4
    assert s.driver["model"] == "operator"
    assert s.expect.goal is not None and not s.expect.collision
    assert s.expect.goal.within <= s.duration


def test_the_three_trials_share_the_maze_and_differ_in_route() -> None:
    scenarios = [load_scenario(p) for p in TRIALS]
    assert all(s.obstacles == scenarios[0].obstacles for s in scenarios)
    assert all(s.expect == scenarios[0].expect for s in scenarios)
    routes = [tuple(map(tuple, s.driver["waypoints"])) for s in scenarios]
    assert len(set(routes)) == 3
    assert len({s.seed for s in scenarios}) == 3


@pytest.mark.parametrize("path", TRIALS, ids=lambda p: p.stem)
def test_the_route_passes_left_right_left_right(path: Path) -> None:
    s = load_scenario(path)
    route = _densify(_route(path))
    cylinders = sorted((o for o in s.obstacles if isinstance(o, Circle)), key=lambda c: c.x)
    sides = []
    for c in cylinders:
        # Where the route crosses the cylinder's x: left of it (driving +x) is +y.
        x_near = min(route, key=lambda p: abs(p[0] - c.x))
        sides.append("left" if x_near[1] > c.y else "right")
    assert sides == ["left", "right", "left", "right"]


@pytest.mark.parametrize("path", TRIALS, ids=lambda p: p.stem)
def test_a_chair_on_the_route_clears_everything_with_room_to_spare(path: Path) -> None:
    # Along the route, heading along each leg, the outline keeps >= 0.5 m from every
    # obstacle: room for pure pursuit cutting corners and the controller slowing turns.
    s = load_scenario(path)
    world = World(s.obstacles)
    route = _densify(_route(path))
    worst = math.inf
    for (ax, ay), (bx, by) in itertools.pairwise(route):
        outline = chair_outline(ax, ay, math.atan2(by - ay, bx - ax), s.chair.length,
                                s.chair.width)
        worst = min(worst, world.clearance(outline).distance)
    assert worst >= 0.5


@pytest.mark.slow
def test_reference_controller_completes_trial1_without_collision(bench_built: Path,
                                                                 tmp_path: Path) -> None:
    out = tmp_path / "maze"
    # Lockstep: the same verdicts as real time (tests/lockstep/test_lockstep_e2e.py), ~40x faster
    # and free of load noise, so every verdict must pass.
    done = subprocess.run([*HILBENCH, "run", str(TRIALS[0]), "--out", str(out),
                           "--clock", "lockstep"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=400)
    record = json.loads((out / "results.json").read_text())["runs"][0]
    verdicts = {v["name"]: v for v in record["verdicts"]}
    assert done.returncode == 0, [v for v in verdicts.values() if not v["passed"]]
    assert verdicts["collision"]["passed"], verdicts["collision"]["detail"]
    assert verdicts["goal"]["passed"], verdicts["goal"]["detail"]
    assert record["metrics"]["min_clearance_m"] > 0.2
    from hilbench.reports.html import write_report

    html = write_report(out).read_text()
    assert 'id="maze-figures"' in html and "97.8" in html
