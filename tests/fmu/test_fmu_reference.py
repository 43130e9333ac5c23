"""An independent numpy implementation of the chair model against the FMU.

The reference shares only the model's definition (fmu/README.md, "Model") with
the C code, not its numerics: mode changes are found by sampling and bisection
instead of closed-form logarithms, there are no internal substeps, and the
position is the Gauss-Legendre quadrature of (v cos(heading), v sin(heading))
along the exact velocity and heading trajectories instead of arcs. A random
command sequence (forward, reverse requests, releases, turns in place,
commands outside the ellipse, slopes, a weak motor, the brake switched off)
with random communication step sizes must give the same states.
"""

from __future__ import annotations

import math
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from support import REPO_ROOT

from hilbench.plant import ChairModel, default_fmu_path

G = 9.80665
NODES, WEIGHTS = np.polynomial.legendre.leggauss(8)


@pytest.fixture(scope="session")
def chair_fmu() -> Path:
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "fmu")], check=True)
    return default_fmu_path()


@dataclass
class ReferenceChair:
    """The chair model, written from its definition with different numerics."""

    tau_v: float = 0.5
    tau_w: float = 0.3
    v_max: float = 0.54
    w_max: float = 1.0
    wheel_base: float = 0.56
    gain_left: float = 1.0
    gain_right: float = 1.0
    v_stop: float = 0.02
    w_stop: float = 0.05
    gravity_leak: float = 0.02
    holding_brake: bool = True
    brake_max_slope: float = 0.1745
    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    v: float = 0.0
    w: float = 0.0

    def _velocities(self, s: np.ndarray, v_t: float, w_t: float) -> tuple[np.ndarray, np.ndarray]:
        return (v_t + (self.v - v_t) * np.exp(-s / self.tau_v),
                w_t + (self.w - w_t) * np.exp(-s / self.tau_w))

    def _heading(self, s: np.ndarray, w_t: float) -> np.ndarray:
        return self.heading + w_t * s + (self.w - w_t) * self.tau_w * (1 - np.exp(-s / self.tau_w))

    def _first_true(self, predicate, length: float) -> float | None:
        """The first s in (0, length] where predicate(s) holds, by sampling then bisection."""
        grid = np.linspace(0.0, length, 257)
        hits = np.nonzero(predicate(grid))[0]
        if hits.size == 0:
            return None
        hi = grid[hits[0]]
        lo = grid[hits[0] - 1]
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            if predicate(np.array([mid]))[0]:
                hi = mid
            else:
                lo = mid
        return float(hi)

    def _advance(self, s_end: float, v_t: float, w_t: float) -> None:
        pieces = max(1, math.ceil(s_end / 5e-4))
        edges = np.linspace(0.0, s_end, pieces + 1)
        a, b = edges[:-1, None], edges[1:, None]
        s = 0.5 * (b - a) * NODES[None, :] + 0.5 * (a + b)
        v, _ = self._velocities(s, v_t, w_t)
        heading = self._heading(s, w_t)
        scale = 0.5 * (b - a)
        self.x += float(np.sum(scale * WEIGHTS * v * np.cos(heading)))
        self.y += float(np.sum(scale * WEIGHTS * v * np.sin(heading)))
        new_heading = float(self._heading(np.array([s_end]), w_t)[0])
        v_new, w_new = self._velocities(np.array([s_end]), v_t, w_t)
        self.heading, self.v, self.w = new_heading, float(v_new[0]), float(w_new[0])

    def step(self, h: float, v_cmd: float, w_cmd: float, slope: float) -> None:
        radius = math.hypot(v_cmd / self.v_max, w_cmd / self.w_max)
        if radius > 1:
            v_cmd, w_cmd = v_cmd / radius, w_cmd / radius
        released = v_cmd == 0 and w_cmd == 0
        can_hold = self.holding_brake and abs(slope) <= self.brake_max_slope
        left_over = h
        while left_over > 0:
            if released and can_hold and abs(self.v) <= self.v_stop and abs(self.w) <= self.w_stop:
                self.v = self.w = 0.0
                return
            reversing = v_cmd * self.v < 0 and abs(self.v) > self.v_stop
            u_v, u_w = (0.0, 0.0) if reversing else (v_cmd, w_cmd)
            half = self.wheel_base / 2
            left = self.gain_left * (u_v - u_w * half)
            right = self.gain_right * (u_v + u_w * half)
            v_t = (left + right) / 2 - self.tau_v * self.gravity_leak * G * math.sin(slope)
            w_t = (right - left) / self.wheel_base

            def stopped(s, v_t=v_t, w_t=w_t):
                v, _ = self._velocities(s, v_t, w_t)
                return np.abs(v) <= self.v_stop

            def brake_engages(s, v_t=v_t, w_t=w_t):
                v, w = self._velocities(s, v_t, w_t)
                return (np.abs(v) <= self.v_stop) & (np.abs(w) <= self.w_stop)

            event = None
            if reversing:
                event = self._first_true(stopped, left_over)
            elif released and can_hold:
                event = self._first_true(brake_engages, left_over)
            if event is None or event >= left_over:
                self._advance(left_over, v_t, w_t)
                return
            self._advance(event, v_t, w_t)
            left_over -= event
            if reversing:
                self.v = math.copysign(self.v_stop, self.v)
            else:
                self.v = self.w = 0.0


def random_program(seed: int) -> list[tuple[float, dict[str, float]]]:
    """(step size, inputs and parameter changes) for about 40 s of driving."""
    rng = np.random.default_rng(seed)
    program: list[tuple[float, dict[str, float]]] = []
    t = 0.0
    while t < 40.0:
        kind = rng.choice(["forward", "reverse", "release", "release", "spin", "outside", "creep"])
        v_cmd, w_cmd = {
            "forward": (rng.uniform(0.1, 0.5), rng.uniform(-0.6, 0.6)),
            "reverse": (rng.uniform(-0.5, -0.1), rng.uniform(-0.6, 0.6)),
            "release": (0.0, 0.0),
            "spin": (0.0, rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.9)),
            "outside": (rng.uniform(-2, 2), rng.uniform(-3, 3)),
            "creep": (rng.uniform(-0.015, 0.015), 0.0),
        }[str(kind)]
        slope = float(rng.choice([0.0, 0.0, 0.06, -0.08, 0.25]))
        change: dict[str, float] = {"v_cmd": float(v_cmd), "w_cmd": float(w_cmd), "slope": slope}
        if rng.random() < 0.15:
            change["motor_gain_left"] = float(rng.uniform(0.7, 1.0))
        if rng.random() < 0.1:
            change["holding_brake"] = float(rng.random() < 0.6)
        # Releases last long enough for the chair to stop and the brake to engage.
        duration = rng.uniform(1.5, 3.5) if kind == "release" else rng.uniform(0.3, 2.0)
        h = float(rng.choice([0.001, 0.004, 0.01, 0.02, 0.05]))
        n = max(1, round(duration / h))
        program.append((h, change))
        program.extend((h, {}) for _ in range(n - 1))
        t += n * h
    return program


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_fmu_agrees_with_an_independent_numpy_model(chair_fmu: Path, seed: int) -> None:
    reference = ReferenceChair()
    inputs = {"v_cmd": 0.0, "w_cmd": 0.0, "slope": 0.0}
    worst_position = 0.0
    seen = {"reversal": 0, "brake": 0}
    with ChairModel(chair_fmu, instance_name=f"reference-{seed}") as model:
        for h, change in random_program(seed):
            for name in ("motor_gain_left", "holding_brake"):
                if name in change:
                    model.set_parameter(name, change[name])
                    attribute = "gain_left" if name == "motor_gain_left" else name
                    setattr(reference, attribute, change[name] if name != "holding_brake"
                            else bool(change[name]))
            inputs.update({k: change[k] for k in inputs if k in change})
            model.set_inputs(inputs["v_cmd"], inputs["w_cmd"], inputs["slope"])
            state = model.do_step(h)
            reference.step(h, inputs["v_cmd"], inputs["w_cmd"], inputs["slope"])
            seen["reversal"] += model.reversal_braking
            seen["brake"] += model.brake_engaged
            assert state.v == pytest.approx(reference.v, abs=1e-11), state
            assert state.w == pytest.approx(reference.w, abs=1e-11), state
            assert state.heading == pytest.approx(reference.heading, abs=1e-10), state
            worst_position = max(worst_position,
                                 math.hypot(state.x - reference.x, state.y - reference.y))
    # Arcs of mean velocities vs. quadrature: second order in the 1 ms substep.
    assert worst_position < 5e-7
    # The sequence exercised the rules it is meant to check.
    assert seen["reversal"] > 0 and seen["brake"] > 0
