"""Replay: the demands of a recorded run, played back by sim time (`hilbench replay`)."""

from __future__ import annotations

import bisect
import math
from typing import Any

from hilbench.drivers.base import Driver, DriverView, Limits, SimTime
from hilbench.drivers.spec import DriverSpecError, SpecReader


class ReplayDriver(Driver):
    """Holds each recorded demand from its time until the next (zero-order hold).

    The samples are the recorded `driver/demand` series, so a replay asked on the same
    20 ms ticks as the recording gives back the very same demands, whatever the new
    controller makes of them. Before the first sample the stick is released.
    """

    def __init__(self, samples: list[tuple[float, float, float]], limits: Limits,
                 params: dict[str, Any]) -> None:
        self.times = [t for t, _, _ in samples]
        self.values = [(v, w) for _, v, w in samples]
        self.limits = limits
        self.params = params
        self._clock = SimTime()

    def demand(self, view: DriverView) -> tuple[float, float]:
        """The recorded demand in force at `view.t`."""
        self._clock.step(view.t)
        # A hair of slack: recorded times are rounded to the microsecond.
        i = bisect.bisect_right(self.times, view.t + 1e-6) - 1
        if i < 0:
            return 0.0, 0.0
        return self.limits.clip(*self.values[i])


def build(reader: SpecReader, *, seed: int, limits: Limits) -> ReplayDriver:
    """A replay from its spec: ``samples = [[t, v_d, w_d], ...]`` in time order."""
    del seed  # a recording has no randomness left in it
    field = reader.field("samples")
    samples: list[tuple[float, float, float]] = []
    for i, row in enumerate(reader.raw_list("samples")):
        ok = (isinstance(row, list | tuple) and len(row) == 3
              and all(isinstance(c, int | float) and not isinstance(c, bool)
                      and math.isfinite(c) for c in row))
        if not ok:
            raise DriverSpecError(f"{field}[{i}]", f"must be [t, v_d, w_d], three finite "
                                                   f"numbers (got {row!r})")
        t, v, w = (float(c) for c in row)
        if samples and t < samples[-1][0]:
            raise DriverSpecError(f"{field}[{i}]", f"t = {t} is before the previous sample's "
                                                   f"{samples[-1][0]}; samples must be in "
                                                   "time order")
        samples.append((t, v, w))
    params = reader.finish("replay")
    params["samples"] = [list(s) for s in samples]
    return ReplayDriver(samples, limits, params)
