"""When a run's outcome is decided before its duration: the scenario's `[end]` rule.

A run may end early when nothing that is left can change its verdicts: the driver's
demand is settled for good (`Driver.settled`), every fault has ended, and the chair has
been at rest for `hold` seconds where the scenario wants it (inside the goal disc, or
inside the stop-clearance band). A collision ends a run as before (the runner's own
rule). What was recorded up to the end is what a full-length run records up to then.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from hilbench.scenario import Scenario

#: At rest, for deciding a run: ten times stricter than the oracles' 0.01 m/s, because a
#: chair that approaches its stop asymptotically still creeps (1 cm in 6 s) below that.
RESTING_V = 0.001  # m/s
RESTING_W = 0.001  # rad/s


def faults_quiet_after(specs: Sequence[Mapping[str, Any]]) -> float:
    """Sim time after which no fault acts any more (inf when one lasts to the end)."""
    end = 0.0
    for spec in specs:
        duration = spec.get("duration")
        if duration is None:
            return math.inf
        end = max(end, float(spec.get("start", 0.0)) + float(duration))
    return end


class DecidedEnd:
    """Asked each tenth of a second by the runner whether the run's outcome is decided."""

    def __init__(self, scenario: Scenario, fault_specs: Sequence[Mapping[str, Any]]) -> None:
        e = scenario.expect
        self.hold = scenario.end.hold
        self.enabled = scenario.end.when_decided and (
            e.goal is not None
            or e.stop_clearance_min is not None or e.stop_clearance_max is not None)
        self.goal = e.goal
        self.band = (e.stop_clearance_min, e.stop_clearance_max)
        self.quiet_after = faults_quiet_after(fault_specs)
        self._since: float | None = None  # when the decided state began

    def check(self, t: float, driver_settled: bool, state: Mapping[str, Any] | None,
              clearance: float | None) -> str | None:
        """Why the run may end now, or None."""
        if not self.enabled or state is None or t < self.quiet_after or not driver_settled:
            self._since = None
            return None
        why = self._decided(state, clearance)
        if why is None:
            self._since = None
            return None
        if self._since is None:
            self._since = t
        if t - self._since + 1e-9 < self.hold:
            return None
        return f"{why}, held {self.hold:g} s (the scenario's [end] rule)"

    def _decided(self, s: Mapping[str, Any], clearance: float | None) -> str | None:
        if abs(s["v"]) >= RESTING_V or abs(s["w"]) >= RESTING_W:
            return None
        g = self.goal
        if g is not None:
            if s["t"] <= g.within and math.hypot(s["x"] - g.x, s["y"] - g.y) <= g.radius:
                return "goal reached and the chair at rest"
            return None
        lo, hi = self.band
        if clearance is None or (lo is not None and clearance < lo) or (
                hi is not None and clearance > hi):
            return None
        return f"the chair at rest {clearance:.2f} m from the obstacle"
