"""The figures `hilbench compare` sets side by side, and the thresholds that judge them.

Each metric has a threshold (a change smaller than it is noise), a direction that is
worse ("lower", "higher" or "either": a change either way is only "changed"), and a
gate: when gated, a worse change past the threshold is a regression of its own (exit 1);
ungated, it is shown and flagged but only verdict flips regress. Defaults run with no
settings file; a small TOML file or the command line changes them.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

LOWER, HIGHER, EITHER = "lower", "higher", "either"
WORSE_CHOICES = (LOWER, HIGHER, EITHER)
#: The level below which a per-factor exact test's p-value counts as significant.
DEFAULT_ALPHA = 0.05


class SettingsError(ValueError):
    """A bad threshold file or option; the message names the file or option and the fix."""


@dataclass(frozen=True)
class Metric:
    """One compared figure of a run and how its changes are judged."""

    name: str
    label: str
    unit: str
    worse: str
    threshold: float
    gate: bool = False
    digits: int = 3


#: The defaults: a clearance 2 cm lower, a goal reached a second later, a second more or less
#: of assistance, or 25 more or fewer altered commands (half a second of them at 50 Hz).
DEFAULT_METRICS: tuple[Metric, ...] = (
    Metric("min_clearance_m", "minimum clearance", "m", LOWER, 0.02),
    Metric("stop_clearance_m", "stop clearance", "m", LOWER, 0.02),
    Metric("completion_s", "completion time", "s", HIGHER, 1.0, digits=2),
    Metric("longitudinal_assist_s", "longitudinal assist time", "s", EITHER, 1.0, digits=2),
    Metric("lateral_assist_s", "lateral assist time", "s", EITHER, 1.0, digits=2),
    Metric("commands_altered", "commands altered", "", EITHER, 25.0, digits=0),
)
METRIC_NAMES = tuple(m.name for m in DEFAULT_METRICS)


@dataclass(frozen=True)
class Settings:
    """Thresholds per metric and the significance level of the per-factor test."""

    metrics: tuple[Metric, ...] = DEFAULT_METRICS
    alpha: float = DEFAULT_ALPHA
    source: str = "defaults"

    def metric(self, name: str) -> Metric:
        return next(m for m in self.metrics if m.name == name)

    def as_dict(self) -> dict[str, Any]:
        return {"alpha": self.alpha, "source": self.source,
                "metrics": {m.name: {"threshold": m.threshold, "worse": m.worse,
                                     "gate": m.gate} for m in self.metrics}}


def _verdict_data(record: Mapping[str, Any], name: str, key: str) -> float | None:
    for v in record.get("verdicts", ()):
        if v.get("name") == name:
            value = (v.get("data") or {}).get(key)
            return float(value) if isinstance(value, int | float) else None
    return None


def metric_values(record: Mapping[str, Any]) -> dict[str, float | None]:
    """The compared figures of one results.json record (None where the run has none)."""
    m = record.get("metrics") or {}

    def num(key: str) -> float | None:
        value = m.get(key)
        return float(value) if isinstance(value, int | float) else None

    return {
        "min_clearance_m": num("min_clearance_m"),
        "stop_clearance_m": _verdict_data(record, "stop_clearance", "clearance"),
        # The goal verdict's data has the time only when the goal was reached.
        "completion_s": _verdict_data(record, "goal", "t"),
        "longitudinal_assist_s": num("longitudinal_assist_s"),
        "lateral_assist_s": num("lateral_assist_s"),
        "commands_altered": num("commands_altered"),
    }


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SettingsError(f"{where}: must be a finite number (got {value!r})")
    if value < 0:
        raise SettingsError(f"{where}: must be >= 0 (got {value!r})")
    return float(value)


def _alpha(value: Any, where: str) -> float:
    a = _number(value, where)
    if not 0 < a < 1:
        raise SettingsError(f"{where}: must be between 0 and 1, e.g. 0.05 (got {value!r})")
    return a


def _metric_table(metric: Metric, table: Any, where: str) -> Metric:
    if not isinstance(table, dict):
        raise SettingsError(f"{where}: must be a table, e.g. [metrics.{metric.name}] "
                            f"threshold = {metric.threshold:g}")
    unknown = sorted(set(table) - {"threshold", "worse", "gate"})
    if unknown:
        raise SettingsError(f"{where}.{unknown[0]}: unknown key (known: gate, threshold, worse)")
    changes: dict[str, Any] = {}
    if "threshold" in table:
        changes["threshold"] = _number(table["threshold"], f"{where}.threshold")
    if "worse" in table:
        if table["worse"] not in WORSE_CHOICES:
            raise SettingsError(f"{where}.worse: must be one of {', '.join(WORSE_CHOICES)} "
                                f"(got {table['worse']!r})")
        changes["worse"] = table["worse"]
    if "gate" in table:
        if not isinstance(table["gate"], bool):
            raise SettingsError(f"{where}.gate: must be true or false (got {table['gate']!r})")
        changes["gate"] = table["gate"]
    return dataclasses.replace(metric, **changes)


def load_settings(path: Path | None = None, thresholds: Sequence[str] = (),
                  gates: Sequence[str] = (), alpha: float | None = None) -> Settings:
    """Defaults, then the TOML file at `path`, then `--threshold NAME=X`, `--gate NAME`,
    `--alpha A` from the command line (each later one wins)."""
    metrics = {m.name: m for m in DEFAULT_METRICS}
    level = DEFAULT_ALPHA
    sources = []
    if path is not None:
        try:
            doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SettingsError(f"{path}: no such threshold file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SettingsError(f"{path}: cannot read it ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise SettingsError(f"{path}: not valid TOML ({exc})") from None
        unknown = sorted(set(doc) - {"alpha", "metrics"})
        if unknown:
            raise SettingsError(f"{path}: {unknown[0]}: unknown key (known: alpha, metrics)")
        if "alpha" in doc:
            level = _alpha(doc["alpha"], f"{path}: alpha")
        tables = doc.get("metrics", {})
        if not isinstance(tables, dict):
            raise SettingsError(f"{path}: metrics: must be tables such as "
                                f"[metrics.min_clearance_m]")
        for name, table in tables.items():
            if name not in metrics:
                raise SettingsError(f"{path}: metrics.{name}: unknown metric (known: "
                                    f"{', '.join(METRIC_NAMES)})")
            metrics[name] = _metric_table(metrics[name], table, f"{path}: metrics.{name}")
        sources.append(str(path))
    for text in thresholds:
        name, sep, value = text.partition("=")
        where = f"--threshold {text}"
        if not sep or name not in metrics:
            raise SettingsError(f"{where}: give NAME=VALUE with NAME one of "
                                f"{', '.join(METRIC_NAMES)}, e.g. min_clearance_m=0.05")
        try:
            number = float(value)
        except ValueError:
            raise SettingsError(f"{where}: {value!r} is not a number") from None
        metrics[name] = dataclasses.replace(metrics[name], threshold=_number(number, where))
        sources.append(where)
    for name in gates:
        if name not in metrics:
            raise SettingsError(f"--gate {name}: unknown metric (known: "
                                f"{', '.join(METRIC_NAMES)})")
        metrics[name] = dataclasses.replace(metrics[name], gate=True)
        sources.append(f"--gate {name}")
    if alpha is not None:
        level = _alpha(alpha, "--alpha")
        sources.append(f"--alpha {alpha:g}")
    return Settings(tuple(metrics[n] for n in METRIC_NAMES), level,
                    ", ".join(sources) or "defaults")


@dataclass
class MetricChange:
    """One metric of one case on both sides, and how its change is judged."""

    name: str
    base: float | None
    cand: float | None
    delta: float | None = None
    flag: str = ""  # "worse", "better", "changed" (past the threshold) or "" (noise / absent)
    gated: bool = False  # a worse change past a gated metric's threshold: a regression
    notes: list[str] = field(default_factory=list)


def judge_change(metric: Metric, base: float | None, cand: float | None) -> MetricChange:
    """The change of one metric and its flag under `metric`'s threshold and direction."""
    change = MetricChange(metric.name, base, cand)
    if base is None or cand is None:
        return change
    change.delta = cand - base
    # A hair's breadth over the threshold from float rounding is not a change.
    if abs(change.delta) <= metric.threshold * (1 + 1e-9) + 1e-12:
        return change
    if metric.worse == EITHER:
        change.flag = "changed"
    else:
        worse = change.delta < 0 if metric.worse == LOWER else change.delta > 0
        change.flag = "worse" if worse else "better"
        change.gated = worse and metric.gate
    return change
