"""Real recorded runs for the report, recording and replay tests (`runs_out` in conftest.py).

Two short runs through `hilbench run` on the userspace CAN: the reference controller
slaloming past a cylinder (assist flags move), and the passthrough DUT driving into a
cylinder (a collision, so the report has a failure and chair outlines to draw). They
are made once per session and merged into one --out folder, as a campaign would be.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

from support import HILBENCH, REPO_ROOT

SLALOM = """
name = "slalom"
description = "reference controller past a cylinder in a corridor"
duration = 16
seed = 5
[chair]
[world]
obstacles = [
  { type = "wall", name = "north", from = [-1.0, 2.0], to = [8.0, 2.0], thickness = 0.2 },
  { type = "wall", name = "south", from = [-1.0, -2.0], to = [8.0, -2.0], thickness = 0.2 },
  { type = "circle", name = "cylinder", x = 2.5, y = 0.0, radius = 0.5 },
]
[driver]
model = "operator"
waypoints = [[1.5, 1.1], [3.5, 1.1], [5.0, 0.0]]
[expect]
collision = false
goal = { x = 5.0, y = 0.0, radius = 0.5, within = 16.0 }
"""

CRASH = """
name = "crash"
description = "passthrough DUT driven into a cylinder"
duration = 8
seed = 9
[chair]
[world]
obstacles = [{ type = "circle", name = "cylinder", x = 2.2, y = 0.1, radius = 0.5 }]
[driver]
model = "keypress"
timeline = [{ t = 0.0, keys = "" }, { t = 0.5, keys = "up" }]
[expect]
collision = false
"""

_CACHE: dict[str, Path] = {}


def _controller(build: Path, name: str) -> str:
    return f"{build / name} --can {{can}} --ultrasonic {{ultrasonic}} --baud {{baud}}"


def recorded_out(root: Path, build: Path) -> Path:
    """An --out folder holding the two runs (made on first use, then reused)."""
    if "out" in _CACHE:
        return _CACHE["out"]
    root.mkdir(parents=True, exist_ok=True)
    # In lockstep: the files these tests read mean the same as in real time, sooner.
    for name, text, dut in (("slalom", SLALOM, "wheelchair-assist"),
                            ("crash", CRASH, "passthrough-dut")):
        scenario = root / f"{name}.toml"
        scenario.write_text(text)
        done = subprocess.run(
            [*HILBENCH, "run", str(scenario), "--clock", "lockstep",
             "--out", str(root / f"out-{name}"),
             "--controller", _controller(build, dut)],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
        assert done.returncode in (0, 1), done.stderr
    out = root / "out"
    (out / "runs").mkdir(parents=True)
    records = []
    for name in ("slalom", "crash"):
        part = root / f"out-{name}"
        for run in (part / "runs").iterdir():
            shutil.copytree(run, out / "runs" / run.name)
        for r in json.loads((part / "results.json").read_text())["runs"]:
            r["run_dir"] = str(out / "runs" / Path(r["run_dir"]).name)
            records.append(r)
    (out / "results.json").write_text(json.dumps({"version": 1, "runs": records}))
    _CACHE["out"] = out
    return out


def records(out: Path) -> dict[str, dict]:
    """results.json records by scenario name."""
    return {r["scenario"]: r for r in json.loads((out / "results.json").read_text())["runs"]}
