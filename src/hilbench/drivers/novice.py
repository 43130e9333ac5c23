"""The novice: means to follow a route, but reacts late, overshoots and shakes the stick."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from hilbench.drivers.base import Driver, DriverView, Limits, SimTime
from hilbench.drivers.expert import Caution, cautious_command, read_caution
from hilbench.drivers.route import FollowSettings, RouteFollower, read_follow_settings
from hilbench.drivers.spec import SpecReader
from hilbench.drivers.stick_dynamics import damping_for_overshoot, second_order_step


class NoviceDriver(Driver):
    """An expert's intention, degraded three ways, in this order:

    1. late: the intention formed at t reaches the hand at t + `reaction_time`;
    2. overshoot: the hand is a second-order system (natural frequency `hand_frequency`
       Hz) whose step response overshoots by `overshoot` (a fraction);
    3. noise: an Ornstein-Uhlenbeck wobble on each axis, standard deviation `noise`
       (fraction of full deflection) and correlation time `noise_time`.
    The result is clipped onto the ellipse, as the joystick's gate would. Once its
    arrival has reached the hand it lets go of the stick: (0, 0) from then on.
    """

    def __init__(
        self,
        settings: FollowSettings,
        caution: Caution,
        limits: Limits,
        rng: np.random.Generator,
        *,
        reaction_time: float,
        overshoot: float,
        hand_frequency: float,
        noise: float,
        noise_time: float,
        params: dict[str, Any],
    ) -> None:
        self.follower = RouteFollower(settings, limits)
        self.caution = caution
        self.limits = limits
        self.rng = rng
        self.reaction_time = reaction_time
        self.zeta = damping_for_overshoot(overshoot)
        self.omega = 2.0 * math.pi * hand_frequency
        self.noise = noise
        self.noise_time = noise_time
        self.params = params
        self._clock = SimTime()
        self._intentions: deque[tuple[float, tuple[float, float]]] = deque()
        self._hand = [[0.0, 0.0], [0.0, 0.0]]  # per axis: position, velocity (deflection units)
        self._wobble = np.zeros(2)
        self._arrived_at: float | None = None

    @property
    def arrived(self) -> bool:
        """Whether the (undelayed) intention has reached the last waypoint."""
        return self.follower.arrived

    def _delayed_intention(self, t: float) -> tuple[float, float]:
        due = t - self.reaction_time
        # Keep the newest intention that is due; older ones can never be needed again.
        while len(self._intentions) > 1 and self._intentions[1][0] <= due + 1e-12:
            self._intentions.popleft()
        if self._intentions and self._intentions[0][0] <= due + 1e-12:
            return self._intentions[0][1]
        return 0.0, 0.0

    def demand(self, view: DriverView) -> tuple[float, float]:
        """The late, overshooting, noisy version of the route-following demand."""
        dt = self._clock.step(view.t)
        v, w = cautious_command(self.follower, self.caution, view)
        self._intentions.append((view.t, (v / self.limits.v_max, w / self.limits.w_max)))
        target = self._delayed_intention(view.t)
        if self.follower.arrived and self._arrived_at is None:
            self._arrived_at = view.t
        if self._arrived_at is not None and view.t >= self._arrived_at + self.reaction_time:
            # Arrived, and the hand knows it: it lets go and the stick springs to centre.
            self._hand = [[0.0, 0.0], [0.0, 0.0]]
            return 0.0, 0.0
        if dt > 0.0:
            for axis in range(2):
                pos, vel = self._hand[axis]
                self._hand[axis] = list(
                    second_order_step(pos, vel, target[axis], dt, self.zeta, self.omega)
                )
            if self.noise > 0.0:
                keep = math.exp(-dt / self.noise_time)
                fresh = self.noise * math.sqrt(1.0 - keep * keep)
                self._wobble = keep * self._wobble + fresh * self.rng.standard_normal(2)
        a_v = self._hand[0][0] + self._wobble[0]
        a_w = self._hand[1][0] + self._wobble[1]
        return self.limits.from_deflection(a_v, a_w)


def build(reader: SpecReader, *, seed: int, limits: Limits) -> NoviceDriver:
    """A novice from its spec."""
    settings = read_follow_settings(reader, limits, speed=0.5 * limits.v_max)
    caution = read_caution(reader, corridor=0.4, stop=0.2, slow=1.2)
    reaction_time = reader.number("reaction_time", 0.6, ge=0, unit="s")
    overshoot = reader.number("overshoot", 0.3, ge=0, lt=1, unit="fraction")
    hand_frequency = reader.number("hand_frequency", 1.0, gt=0, unit="Hz")
    noise = reader.number("noise", 0.08, ge=0, le=1, unit="fraction of full deflection")
    noise_time = reader.number("noise_time", 0.3, gt=0, unit="s")
    return NoviceDriver(
        settings,
        caution,
        limits,
        np.random.default_rng(seed),
        reaction_time=reaction_time,
        overshoot=overshoot,
        hand_frequency=hand_frequency,
        noise=noise,
        noise_time=noise_time,
        params=reader.finish("novice"),
    )
