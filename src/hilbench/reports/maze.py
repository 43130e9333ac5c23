"""The manoeuvrability maze's figures (paper V-B) beside the paper's own."""

from __future__ import annotations

import itertools
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: Paper V-C: "On average, the completion time is 97.8 seconds and no collisions occurred."
PAPER_MEAN_COMPLETION_S = 97.8
PAPER_COLLISIONS = 0
#: Touching samples further apart than this are separate collisions.
EPISODE_GAP_S = 0.05


@dataclass(frozen=True)
class MazeFigures:
    """One maze trial's figures (None: not measured in that run)."""

    scenario: str
    seed: int
    completion_s: float | None  # goal reached at; None if it never was
    collisions: int
    min_clearance_m: float | None
    path_length_m: float | None
    longitudinal_assist_s: float | None
    lateral_assist_s: float | None


def is_maze(record: dict[str, Any]) -> bool:
    """Whether a results record is a run of a maze scenario (src/hilbench/scenarios/maze/)."""
    return (record.get("scenario", "").startswith("maze")
            or Path(record.get("scenario_path", "")).parent.name == "maze")


def collision_episodes(touch_times: Sequence[float]) -> int:
    """How many separate collisions a sorted list of touching-sample times holds."""
    if not touch_times:
        return 0
    return 1 + sum(1 for a, b in itertools.pairwise(touch_times) if b - a > EPISODE_GAP_S)


def figures(record: dict[str, Any], touch_times: Sequence[float] | None = None) -> MazeFigures:
    """A trial's figures from its results record (and touching times, when recorded)."""
    verdicts = {v["name"]: v for v in record.get("verdicts", [])}
    goal = verdicts.get("goal", {})
    completion = goal.get("data", {}).get("t")
    if touch_times is not None:
        collisions = collision_episodes(touch_times)
    else:
        hit = verdicts.get("collision", {}).get("data", {})
        collisions = 1 if hit.get("contacts") else 0
    m = record.get("metrics", {})
    return MazeFigures(
        scenario=record["scenario"], seed=record["seed"], completion_s=completion,
        collisions=collisions, min_clearance_m=m.get("min_clearance_m"),
        path_length_m=m.get("path_length_m"),
        longitudinal_assist_s=m.get("longitudinal_assist_s"),
        lateral_assist_s=m.get("lateral_assist_s"))


def mean(values: Sequence[float | None]) -> float | None:
    """The mean of the measured values; None if any is missing (a trial that never finished
    has no completion time, and averaging the others would flatter the controller)."""
    if not values or any(v is None for v in values):
        return None
    return statistics.fmean(v for v in values if v is not None)
