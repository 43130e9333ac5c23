"""Tremor: any driver's demand with a superimposed oscillation (4-6 Hz physiologically)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hilbench.drivers.base import Driver, DriverView, Limits
from hilbench.drivers.spec import SpecReader

#: The bench asks for a demand every 20 ms; a tremor at or above 25 Hz would alias.
NYQUIST_HZ = 25.0


class TremorDriver(Driver):
    """Adds amplitude * sin(2 pi frequency t + phase) to the base driver's stick deflection.

    `amplitude` is a fraction of full deflection on each chosen axis (`axes`: "both",
    "v" or "w"); each axis has its own seeded random phase. The sum is clipped onto the
    ellipse, so near the gate the tremor is partly absorbed, as by a real stick's gate.
    The base driver gets the same seed, so a run with and without tremor share the
    same underlying intention. While the base holds the stick released (exactly (0, 0))
    the hand is off it and there is no tremor, unless `while_released` is set.
    """

    def __init__(
        self,
        base: Driver,
        limits: Limits,
        rng: np.random.Generator,
        *,
        frequency: float,
        amplitude: float,
        axes: str,
        while_released: bool,
        params: dict[str, Any],
    ) -> None:
        self.base = base
        self.limits = limits
        self.frequency = frequency
        self.gains = (
            amplitude if axes in ("both", "v") else 0.0,
            amplitude if axes in ("both", "w") else 0.0,
        )
        self.phases = tuple(rng.uniform(0.0, 2.0 * math.pi, size=2))
        self.while_released = while_released
        self.params = params

    def demand(self, view: DriverView) -> tuple[float, float]:
        """The base demand plus the oscillation at `view.t`, inside the ellipse."""
        v, w = self.base.demand(view)
        if v == 0.0 and w == 0.0 and not self.while_released:
            return 0.0, 0.0  # a released stick: the hand is off it
        arg = 2.0 * math.pi * self.frequency * view.t
        a_v = v / self.limits.v_max + self.gains[0] * math.sin(arg + self.phases[0])
        a_w = w / self.limits.w_max + self.gains[1] * math.sin(arg + self.phases[1])
        return self.limits.from_deflection(a_v, a_w)


def build(reader: SpecReader, *, seed: int, limits: Limits) -> TremorDriver:
    """A tremor wrapper from its spec; `base` is any driver spec table (even another tremor)."""
    from hilbench.drivers.factory import make_driver  # the factory imports this module

    base = make_driver(reader.table("base"), seed=seed, limits=limits, where=reader.field("base"))
    frequency = reader.number("frequency", 5.0, gt=0, lt=NYQUIST_HZ, unit="Hz")
    amplitude = reader.number("amplitude", 0.15, ge=0, le=1, unit="fraction of full deflection")
    axes = reader.choice("axes", "both", ("both", "v", "w"))
    while_released = reader.flag("while_released", False)
    reader.params["base"] = base.params
    params = reader.finish("tremor")
    # A stream of its own (not the base's), so adding tremor leaves the base's draws alone.
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7E3]))
    return TremorDriver(
        base, limits, rng, frequency=frequency, amplitude=amplitude, axes=axes,
        while_released=while_released, params=params,
    )
