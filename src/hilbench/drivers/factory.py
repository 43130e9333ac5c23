"""Building a driver from its scenario spec table."""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from typing import Any

from hilbench.drivers import (
    blind,
    expert,
    keypress,
    naughty_child,
    novice,
    operator_driver,
    replay,  # recorded demands played back, for `hilbench replay`
    tremor,
)
from hilbench.drivers.base import Driver, Limits
from hilbench.drivers.spec import DriverSpecError, SpecReader

Builder = Callable[..., Driver]

#: model name -> (class, builder taking (reader, *, seed, limits)).
_REGISTRY: dict[str, tuple[type[Driver], Builder]] = {
    "keypress": (keypress.KeypressDriver, keypress.build),
    "blind": (blind.BlindDriver, blind.build),
    "naughty_child": (naughty_child.NaughtyChildDriver, naughty_child.build),
    "expert": (expert.ExpertDriver, expert.build),
    "novice": (novice.NoviceDriver, novice.build),
    "tremor": (tremor.TremorDriver, tremor.build),
    "operator": (operator_driver.OperatorDriver, operator_driver.build),
    "replay": (replay.ReplayDriver, replay.build),
}

MODELS: dict[str, type[Driver]] = {name: cls for name, (cls, _) in _REGISTRY.items()}


def make_driver(
    spec: Mapping[str, Any], *, seed: int, limits: Limits, where: str = "driver"
) -> Driver:
    """The driver a spec table describes, e.g. ``{model = "blind", hold_min = 0.5}``.

    `seed` seeds the model's numpy Generator; `where` prefixes field names in errors.
    Raises DriverSpecError naming the field for an unknown model or a bad parameter.
    """
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0 (got {seed!r})")
    seed = int(seed)  # numpy integers from a campaign sweep are fine too
    if not isinstance(limits, Limits):
        raise TypeError(f"limits must be a hilbench.drivers.Limits (got {type(limits).__name__})")
    reader = SpecReader(spec, where)
    model = spec.get("model")
    valid = ", ".join(sorted(_REGISTRY))
    if model is None:
        raise DriverSpecError(reader.field("model"), f"is required (one of: {valid})")
    if not isinstance(model, str) or model not in _REGISTRY:
        raise DriverSpecError(reader.field("model"), f"unknown model {model!r} (valid: {valid})")
    _, builder = _REGISTRY[model]
    return builder(reader, seed=seed, limits=limits)
