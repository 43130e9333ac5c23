"""The paper's arrow-key operator (V-A): a timeline of which arrow keys are held."""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hilbench.drivers.base import Driver, DriverView, Limits, SimTime
from hilbench.drivers.spec import DriverSpecError, SpecReader

ARROW_KEYS = ("up", "down", "left", "right")


def parse_keys(keys: object, field: str) -> frozenset[str]:
    """The set of arrow keys in a '+'-joined string such as "up+left" ("" = released)."""
    if not isinstance(keys, str):
        raise DriverSpecError(field, f'must be a string such as "up+left" or "" (got {keys!r})')
    if keys.strip() == "":
        return frozenset()
    tokens = [k.strip().lower() for k in keys.split("+")]
    for token in tokens:
        if token not in ARROW_KEYS:
            raise DriverSpecError(
                field, f"unknown key {token!r} in {keys!r} (valid: {', '.join(ARROW_KEYS)})"
            )
    held = frozenset(tokens)
    if len(held) != len(tokens):
        raise DriverSpecError(field, f"repeats a key in {keys!r}")
    for a, b in (("up", "down"), ("left", "right")):
        if a in held and b in held:
            raise DriverSpecError(field, f"holds both {a!r} and {b!r} in {keys!r}; pick one")
    return held


class KeypressDriver(Driver):
    """Arrow keys held over time, as the paper's operator drove the safety tests.

    up/down ask for +/-`v_key`, left/right for +/-`w_key` (left is counter-clockwise);
    a diagonal that would leave the ellipse is scaled onto it, keeping its direction.
    `ramp` is the time a real stick takes to travel from centre to full deflection
    (0 = the keyboard's instant step). The last entry holds until the run ends.
    """

    def __init__(
        self,
        timeline: list[tuple[float, frozenset[str]]],
        limits: Limits,
        *,
        v_key: float,
        w_key: float,
        ramp: float,
        params: dict[str, Any],
    ) -> None:
        self.limits = limits
        self.times = [t for t, _ in timeline]
        self.targets = [self._deflection(keys, v_key, w_key) for _, keys in timeline]
        self.ramp = ramp
        self.params = params
        self._clock = SimTime()
        self._stick = np.zeros(2)
        self._stick_t: float | None = None

    def _deflection(self, keys: frozenset[str], v_key: float, w_key: float) -> np.ndarray:
        a_v = (("up" in keys) - ("down" in keys)) * v_key / self.limits.v_max
        a_w = (("left" in keys) - ("right" in keys)) * w_key / self.limits.w_max
        r = math.hypot(a_v, a_w)
        scale = 1.0 / r if r > 1.0 else 1.0
        return np.array([a_v * scale, a_w * scale])

    def settled(self, t: float) -> bool:
        """Past the last key change, once the stick has travelled to it."""
        return t >= self.times[-1] + self.ramp

    def target_at(self, t: float) -> np.ndarray:
        """The deflection the held keys ask for at time `t` (released before the first entry)."""
        i = bisect.bisect_right(self.times, t) - 1
        return self.targets[i] if i >= 0 else np.zeros(2)

    def demand(self, view: DriverView) -> tuple[float, float]:
        """The stick position at `view.t`, integrated exactly over every key change since."""
        self._clock.step(view.t)
        t = view.t
        if self._stick_t is None:
            self._stick_t = min(t, self.times[0])
        # Walk the key changes between queries so the answer does not depend on call rate.
        while self._stick_t < t:
            i = bisect.bisect_right(self.times, self._stick_t)
            seg_end = min(self.times[i], t) if i < len(self.times) else t
            target = self.target_at(self._stick_t)
            if self.ramp == 0.0:
                self._stick = target.copy()
            else:
                step = (seg_end - self._stick_t) / self.ramp
                self._stick = self._stick + np.clip(target - self._stick, -step, step)
            self._stick_t = seg_end
        if self.ramp == 0.0:
            self._stick = self.target_at(t).copy()
        return self.limits.from_deflection(float(self._stick[0]), float(self._stick[1]))


def build(reader: SpecReader, *, seed: int, limits: Limits) -> KeypressDriver:
    """A keypress driver from its spec (the seed is unused: it is deterministic)."""
    del seed
    v_key = reader.number("v_key", limits.v_max, gt=0, le=limits.v_max, unit="m/s")
    # Half the turn rate by default: a full-rate pivot at 1 rad/s is harsh for a seated
    # user, and with full forward speed the diagonal still lands on the ellipse.
    w_key = reader.number("w_key", 0.5 * limits.w_max, gt=0, le=limits.w_max, unit="rad/s")
    ramp = reader.number("ramp", 0.0, ge=0, unit="s")
    entries = reader.raw_list("timeline")
    timeline: list[tuple[float, frozenset[str]]] = []
    recorded: list[dict[str, Any]] = []
    for i, entry in enumerate(entries):
        where = f"{reader.field('timeline')}[{i}]"
        if not isinstance(entry, Mapping):
            raise DriverSpecError(
                where, f'must be a table {{t = ..., keys = "..."}} (got {entry!r})'
            )
        for key in entry:
            if key not in ("t", "keys"):
                raise DriverSpecError(f"{where}.{key}", "unknown field (valid: t, keys)")
        t = entry.get("t")
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or t < 0:
            raise DriverSpecError(f"{where}.t", f"must be a number of seconds >= 0 (got {t!r})")
        if timeline and t <= timeline[-1][0]:
            raise DriverSpecError(
                f"{where}.t", f"must be later than the previous entry's t ({timeline[-1][0]:g})"
            )
        if "keys" not in entry:
            raise DriverSpecError(f"{where}.keys", 'is required ("" releases every key)')
        timeline.append((float(t), parse_keys(entry["keys"], f"{where}.keys")))
        recorded.append({"t": float(t), "keys": entry["keys"]})
    reader.params["timeline"] = recorded
    params = reader.finish("keypress")
    return KeypressDriver(timeline, limits, v_key=v_key, w_key=w_key, ramp=ramp, params=params)
