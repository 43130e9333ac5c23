"""What a report shows of one run, pulled from its results record and recordings."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hilbench.recording.bus_log import load_series
from hilbench.world.geometry import Obstacle

#: CONTROLLER_STATUS nearest_d when the controller sees nothing (docs/contracts/can.md), in metres.
NEAREST_NONE_M = 0xFFFF / 1000.0

Points = list[tuple[float, float | None]]

#: The bus keys a report draws; load_run skips the others' lines unparsed.
REPORT_KEYS = ("plant/state", "world/contact", "driver/demand", "can/MOTOR_COMMAND",
               "can/CONTROLLER_STATUS")


@dataclass
class RunView:
    """One run's record and the series its report section draws."""

    record: dict[str, Any]
    run_dir: Path | None
    obstacles: tuple[Obstacle, ...] = ()
    chair_size: tuple[float, float] = (1.10, 0.66)
    start: tuple[float, float] | None = None
    goal: tuple[float, float, float] | None = None  # x, y, radius
    scenario_note: str = ""  # why the world could not be drawn, if it could not
    recording_note: str = ""  # why the recording is missing, if it is
    pose: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, x, y, v
    contacts: list[tuple[float, list[list[float]]]] = field(default_factory=list)  # touching
    series: dict[str, Points] = field(default_factory=dict)
    #: The trajectory's SVG path as drawn, by the pixel mapping it was drawn with (the
    #: maze's overlay of all trials reuses each trial's own, drawn in its worker process).
    speed_paths: dict[tuple[float, ...], str] = field(default_factory=dict)

    @property
    def anchor(self) -> str:
        """The HTML id of this run's section."""
        return "run-" + "".join(c if c.isalnum() else "-" for c in
                                f"{self.record['scenario']}-seed{self.record['seed']}")


def _signals(frames: list[dict[str, Any]], names: tuple[str, ...], scale: float = 1.0
             ) -> dict[str, Points]:
    """Each of `names` as (t, value) from the frames' decoded signals."""
    timed = [(f["t"], f["signals"]) for f in frames if "signals" in f]
    return {name: [(t, float(s[name]) * scale) for t, s in timed if name in s]
            for name in names}


def _run_dir(record: dict[str, Any], out_dir: Path) -> Path | None:
    # results.json may have moved with its folder: prefer the copy next to it.
    name = Path(record.get("run_dir", "")).name
    for cand in (out_dir / "runs" / name, Path(record.get("run_dir", ""))):
        if name and (cand / "bus.jsonl").is_file():
            return cand
    return None


def _scenario(view: RunView, out_dir: Path) -> None:
    from hilbench.scenario import ScenarioError, load_scenario

    path = Path(view.record.get("scenario_path", ""))
    candidates = [path] if path.is_absolute() else [path, out_dir / path, out_dir.parent / path]
    for cand in candidates:
        if not cand.is_file():
            continue
        try:
            s = load_scenario(cand)
        except ScenarioError as exc:
            view.scenario_note = f"scenario not drawn: {exc}"
            return
        view.obstacles = s.obstacles
        view.chair_size = (s.chair.length, s.chair.width)
        view.start = (s.chair.x, s.chair.y)
        if s.expect.goal is not None:
            view.goal = (s.expect.goal.x, s.expect.goal.y, s.expect.goal.radius)
        return
    view.scenario_note = f"scenario file {path} not found: walls and obstacles not drawn"


def load_run(record: dict[str, Any], out_dir: Path) -> RunView:
    """The RunView of one results.json record, reading its run folder under `out_dir`."""
    view = RunView(record=record, run_dir=_run_dir(record, out_dir))
    _scenario(view, out_dir)
    if view.run_dir is None:
        view.recording_note = (f"no recording found for {record.get('run_dir')!r} "
                               f"(expected {out_dir / 'runs'}/<run>/bus.jsonl)")
        return view
    try:
        s = load_series(view.run_dir, REPORT_KEYS)
    except (OSError, ValueError) as exc:
        view.recording_note = f"recording unreadable: {exc}"
        return view
    try:
        states = s.get("plant/state", [])
        view.pose = [(p["t"], p["x"], p["y"], p["v"]) for p in states]
        view.contacts = [(c["t"], c["outline"]) for c in s.get("world/contact", [])
                         if c.get("collided") and c.get("outline")]
        demand = s.get("driver/demand", [])
        cmd = s.get("can/MOTOR_COMMAND", [])
        status = s.get("can/CONTROLLER_STATUS", [])
        commanded = _signals(cmd, ("v_cmd", "w_cmd", "longitudinal_assist", "lateral_assist",
                                   "safe_stop"))
        view.series = {
            "v_d": [(p["t"], p["v_d"]) for p in demand],
            "w_d": [(p["t"], p["w_d"]) for p in demand],
            "v_cmd": commanded["v_cmd"],
            "w_cmd": commanded["w_cmd"],
            "v": [(p["t"], p["v"]) for p in states],
            "w": [(p["t"], p["w"]) for p in states],
            "nearest_d": [(t, None if v is None or v >= NEAREST_NONE_M - 1e-9 else v)
                          for t, v in _signals(status, ("nearest_d",), 1e-3)["nearest_d"]],
            "clearance": [(c["t"], c["clearance"]) for c in s.get("world/contact", [])],
            "longitudinal_assist": commanded["longitudinal_assist"],
            "lateral_assist": commanded["lateral_assist"],
            "safe_stop": commanded["safe_stop"],
        }
    except (KeyError, TypeError, AttributeError) as exc:
        # A recorder line of the right shape whose payload lacks a field the report
        # draws (another tool's sample on our key): say so, draw nothing of it.
        view.pose, view.contacts, view.series = [], [], {}
        view.recording_note = (f"recording unreadable: {view.run_dir / 'bus.jsonl'}: a "
                               f"sample lacks the field {exc} the report draws")
    return view


def load_results(out_dir: Path) -> list[dict[str, Any]]:
    """The run records of out_dir/results.json; ValueError naming the file if it is bad."""
    path = Path(out_dir) / "results.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file (run `hilbench run ... --out "
                         f"{out_dir}` first)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("version") != 1 or not isinstance(
            doc.get("runs"), list):
        raise ValueError(f"{path}: expected {{\"version\": 1, \"runs\": [...]}}")
    for i, r in enumerate(doc["runs"]):
        missing = [k for k in ("scenario", "seed", "verdicts", "passed") if k not in r]
        if missing:
            raise ValueError(f"{path}: runs[{i}] lacks {', '.join(missing)}")
    return doc["runs"]
