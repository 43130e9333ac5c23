"""A human hand on a joystick as a second-order system: the source of overshoot."""

from __future__ import annotations

import math


def damping_for_overshoot(overshoot: float) -> float:
    """The damping ratio whose step response overshoots by `overshoot` (0 -> 1, critical)."""
    if not 0.0 <= overshoot < 1.0:
        raise ValueError(f"overshoot must be in [0, 1) (got {overshoot})")
    if overshoot == 0.0:
        return 1.0
    log_os = math.log(overshoot)
    return -log_os / math.sqrt(math.pi**2 + log_os**2)


def second_order_step(
    position: float, velocity: float, target: float, dt: float, zeta: float, omega: float
) -> tuple[float, float]:
    """Advance x'' + 2 zeta omega x' + omega^2 (x - target) = 0 by `dt` exactly.

    The target is held over the step; 0 < zeta <= 1 (under- or critically damped).
    """
    e0, v0 = position - target, velocity
    decay = math.exp(-zeta * omega * dt)
    if zeta < 1.0:
        omega_d = omega * math.sqrt(1.0 - zeta * zeta)
        a, b = e0, (v0 + zeta * omega * e0) / omega_d
        c, s = math.cos(omega_d * dt), math.sin(omega_d * dt)
        e = decay * (a * c + b * s)
        de = decay * ((omega_d * b - zeta * omega * a) * c - (zeta * omega * b + omega_d * a) * s)
    else:
        a, b = e0, v0 + omega * e0
        e = (a + b * dt) * decay
        de = (b - omega * (a + b * dt)) * decay
    return target + e, de
