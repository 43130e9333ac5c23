"""Helpers shared by the test modules (fixtures live in conftest.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

#: The checkout the tests run from (the C sources and their build folders live here).
REPO_ROOT = Path(__file__).resolve().parents[1]

#: `hilbench` as the tests start it: this interpreter, so the checkout's package.
HILBENCH = [sys.executable, "-m", "hilbench"]


def hilbench(*args: str, timeout: float = 600, cwd: Path = REPO_ROOT,
             **kwargs) -> subprocess.CompletedProcess[str]:
    """Run `hilbench ARGS...` to completion and return it (output captured as text)."""
    return subprocess.run([*HILBENCH, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, **kwargs)


def results(out: Path) -> list[dict]:
    """The run records of a `hilbench run --out` folder."""
    return json.loads((out / "results.json").read_text())["runs"]


def verdicts(run: dict) -> dict[str, bool]:
    """A run record's verdicts by name."""
    return {v["name"]: v["passed"] for v in run["verdicts"]}


def bus_samples(run: dict, key: str) -> list[dict]:
    """The payloads a run recorded on bus key `key` (its bus.jsonl), in order."""
    lines = (Path(run["run_dir"]) / "bus.jsonl").read_text().splitlines()
    return [s["p"] for s in map(json.loads, lines) if s["key"] == key]


def degraded(run: dict) -> bool:
    """Whether a real-time run fell behind the wall clock (no evidence either way)."""
    return bool(run["timing"].get("degraded"))


def cylinder_ahead(x: float, duration: float, *, press_at: float = 0.5,
                   description: str = "", expect: str = "collision = false") -> str:
    """A scenario's TOML: a 0.25 m cylinder `x` metres ahead, the driver pressing "up" from
    `press_at` s; `expect` is the body of its [expect] table."""
    return f"""\
description = "{description or f'cylinder {x:g} m ahead, driving at it'}"
duration = {duration:g}
[chair]
x = 0.0
y = 0.0
heading_deg = 0.0
[world]
obstacles = [{{ type = "circle", name = "cylinder", x = {x:g}, y = 0.0, radius = 0.25 }}]
[driver]
model = "keypress"
timeline = [{{ t = 0.0, keys = "" }}, {{ t = {press_at:g}, keys = "up" }}]
[expect]
{expect}
"""
