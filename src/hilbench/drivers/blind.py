"""The blind driver of the paper's ref. [3]: random demands, uniform over the ellipse."""

from __future__ import annotations

import math

import numpy as np

from hilbench.drivers.base import Driver, DriverView, Limits, SimTime
from hilbench.drivers.spec import SpecReader


def sample_ellipse(rng: np.random.Generator, limits: Limits) -> tuple[float, float]:
    """One demand drawn with uniform density over the area of the admissible ellipse.

    The radius is sqrt(U): the area inside radius r grows as r^2, so a uniform radius
    would crowd the centre.
    """
    r = math.sqrt(rng.random())
    phi = 2.0 * math.pi * rng.random()
    return limits.clip(limits.v_max * r * math.cos(phi), limits.w_max * r * math.sin(phi))


class BlindDriver(Driver):
    """Ignores the world: holds a uniformly drawn demand for a uniform random time.

    Each hold lasts U[`hold_min`, `hold_max`] seconds of sim time. The sequence of
    demands is a function of the seed and sim time only, not of how often it is asked.
    """

    def __init__(
        self, rng: np.random.Generator, limits: Limits, hold_min: float, hold_max: float,
        params: dict,
    ) -> None:
        self.rng = rng
        self.limits = limits
        self.hold_min = hold_min
        self.hold_max = hold_max
        self.params = params
        self._clock = SimTime()
        self._current = (0.0, 0.0)
        self._until: float | None = None

    def demand(self, view: DriverView) -> tuple[float, float]:
        """The demand held at `view.t` (drawing new ones for every hold that has ended)."""
        self._clock.step(view.t)
        if self._until is None:
            self._until = view.t
        while view.t >= self._until:
            self._current = sample_ellipse(self.rng, self.limits)
            self._until += self.rng.uniform(self.hold_min, self.hold_max)
        return self._current


def build(reader: SpecReader, *, seed: int, limits: Limits) -> BlindDriver:
    """A blind driver from its spec."""
    hold_min = reader.number("hold_min", 0.5, gt=0, unit="s")
    hold_max = reader.number("hold_max", max(2.0, hold_min), ge=hold_min, unit="s",
                             bound_name="hold_min")
    params = reader.finish("blind")
    return BlindDriver(np.random.default_rng(seed), limits, hold_min, hold_max, params)
