"""What every driver model shares: what it sees, the admissible set, the interface."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


@dataclass
class DriverView:
    """What a driver can see at sim time `t`: the chair's pose and velocities, the world.

    Pose in the world frame (m, rad, heading counter-clockwise from +x); `v` (m/s) and
    `w` (rad/s, positive counter-clockwise) are the chair's actual velocities. `obstacles`
    are `hilbench.world.geometry` shapes (Circle, Segment, Polygon).
    """

    t: float
    x: float
    y: float
    heading: float
    v: float
    w: float
    obstacles: Sequence[object] = ()


@dataclass(frozen=True)
class Limits:
    """The admissible joystick set: the ellipse (v/v_max)^2 + (w/w_max)^2 <= 1."""

    v_max: float = 0.54
    w_max: float = 1.0

    def __post_init__(self) -> None:
        for name in ("v_max", "w_max"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"limits.{name}: must be a finite number > 0 (got {value!r})")

    def norm(self, v: float, w: float) -> float:
        """The demand's radius in the unit disc the ellipse maps to (1 on the boundary)."""
        return math.hypot(v / self.v_max, w / self.w_max)

    def contains(self, v: float, w: float) -> bool:
        """Whether (v, w) is inside or on the admissible ellipse."""
        return (v / self.v_max) ** 2 + (w / self.w_max) ** 2 <= 1.0

    def clip(self, v: float, w: float) -> tuple[float, float]:
        """Scale (v, w) radially onto the ellipse if it lies outside; keeps its direction.

        Radial scaling keeps the ratio w/v, i.e. the path curvature the driver asked for.
        """
        if self.contains(v, w):
            return v, w
        # A hair inside so float rounding can never put the result outside; the max() is for
        # points whose hypot rounds to 1 while the sum of squares rounds above it.
        scale = (1.0 - 1e-12) / max(self.norm(v, w), 1.0)
        return v * scale, w * scale

    def from_deflection(self, a_v: float, a_w: float) -> tuple[float, float]:
        """Map a normalised stick deflection (unit-disc coordinates) to a clipped demand."""
        return self.clip(a_v * self.v_max, a_w * self.w_max)


class Driver(ABC):
    """A driver model: asked for its joystick demand once per control period (sim time).

    `params` holds the documented parameters in force, defaults filled in, as a spec
    table that `make_driver` accepts again (so a recorded run can rebuild its driver).
    """

    params: dict[str, Any]

    @abstractmethod
    def demand(self, view: DriverView) -> tuple[float, float]:
        """The demand (v_d m/s, w_d rad/s) at `view.t`; always inside the admissible ellipse."""

    def settled(self, t: float) -> bool:
        """Whether the demand stays what it is now for the rest of the run, whatever the
        chair does (a run may then end once its outcome is decided). Most models: never."""
        return False


class SimTime:
    """Tracks a driver's last query time so models integrate over sim time, not calls."""

    def __init__(self) -> None:
        self.last: float | None = None

    def step(self, t: float) -> float:
        """Seconds since the previous query (0 on the first); rejects time going backwards."""
        if not math.isfinite(t):
            raise ValueError(f"driver view.t must be finite (got {t!r})")
        if self.last is None:
            self.last = t
            return 0.0
        dt = t - self.last
        if dt < -1e-9:
            raise ValueError(
                f"driver view.t went backwards ({t} after {self.last}); "
                "create a new driver for a new run"
            )
        self.last = max(t, self.last)
        return max(dt, 0.0)


def wrap_angle(a: float) -> float:
    """An angle wrapped into (-pi, pi]."""
    wrapped = math.remainder(a, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped
