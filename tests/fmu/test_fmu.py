"""The chair-dynamics FMU, through fmpy: FMI conformance, closed-form physics, bad input.

Every test runs the real fmu/build/wheelchair.fmu (built by the session
fixture), either through hilbench.plant.ChairModel or through fmpy's FMU2Slave
directly where the FMI-level behaviour (status codes, logging) is the point.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Error,
)
from fmpy.validation import validate_fmu, validate_model_description
from support import REPO_ROOT

from hilbench.plant import ChairModel, ChairState, default_fmu_path

G = 9.80665
DEFAULTS = {
    "tau_v": 0.5,
    "tau_w": 0.3,
    "v_max": 0.54,
    "w_max": 1.0,
    "wheel_base": 0.56,
    "wheel_radius": 0.17,
    "v_stop": 0.02,
    "w_stop": 0.05,
    "gravity_leak": 0.02,
    "brake_max_slope": 0.1745,
}


@pytest.fixture(scope="session")
def chair_fmu() -> Path:
    """The chair FMU, built from the sources so a fresh clone works."""
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "fmu")], check=True)
    path = default_fmu_path()
    assert path.is_file()
    return path


def run(model: ChairModel, seconds: float, h: float) -> list[ChairState]:
    """Step `model` for `seconds` with step h; the states after each step."""
    n = round(seconds / h)
    return [model.do_step(h) for _ in range(n)]


class RawInstance:
    """An FMU2Slave with a logger that keeps messages, initialised and in step mode."""

    def __init__(self, path: Path, name: str = "raw") -> None:
        self.md = read_model_description(str(path))
        self.unzip = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        def on_log(_env, _name, status, _category, message) -> None:
            self.messages.append((status, message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(on_log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(self.callbacks))
        self.fmu.instantiate(callbacks=self.callbacks)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def set(self, **values: float) -> None:
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def step(self, h: float) -> None:
        self.fmu.doStep(self.t, h)
        self.t += h

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)


@pytest.fixture
def raw(chair_fmu: Path) -> Iterator[RawInstance]:
    instance = RawInstance(chair_fmu)
    yield instance
    instance.close()


# --------------------------------------------------------------- conformance


def test_validate_fmu_reports_no_problem(chair_fmu: Path) -> None:
    assert validate_fmu(str(chair_fmu)) == []
    md = read_model_description(str(chair_fmu), validate=True)
    problems = validate_model_description(
        md, validate_variable_names=True, validate_model_structure=True
    )
    assert problems == []
    assert md.fmiVersion == "2.0"
    assert md.coSimulation is not None and md.modelExchange is None
    causality = {v.name: v.causality for v in md.modelVariables}
    for name in ("v_cmd", "w_cmd", "slope"):
        assert causality[name] == "input"
    for name in ("x", "y", "heading", "v", "w", "omega_left", "omega_right"):
        assert causality[name] == "output"
    tunable = {v.name for v in md.modelVariables if v.variability == "tunable"}
    assert {"tau_v", "tau_w", "v_max", "w_max", "wheel_base", "wheel_radius",
            "motor_gain_left", "motor_gain_right"} <= tunable


def test_defaults_in_the_fmu_are_the_documented_ones(chair_fmu: Path) -> None:
    defaults = ChairModel.default_parameters(chair_fmu)
    for name, value in DEFAULTS.items():
        assert defaults[name] == pytest.approx(value, rel=1e-15), name
    readme = (REPO_ROOT / "fmu" / "README.md").read_text()
    for name in defaults:
        assert f"`{name}`" in readme, f"fmu/README.md does not document {name}"


def test_simulate_fmu_runs(chair_fmu: Path) -> None:
    result = simulate_fmu(
        str(chair_fmu), stop_time=4.0, output_interval=0.01,
        start_values={"v_cmd": 0.3, "w_cmd": 0.2},
    )
    assert result["time"][-1] == pytest.approx(4.0)
    v_expected = 0.3 * (1 - math.exp(-4.0 / DEFAULTS["tau_v"]))
    w_expected = 0.2 * (1 - math.exp(-4.0 / DEFAULTS["tau_w"]))
    assert result["v"][-1] == pytest.approx(v_expected, abs=1e-12)
    assert result["w"][-1] == pytest.approx(w_expected, abs=1e-12)
    assert result["x"][-1] > 0.5 and result["y"][-1] > 0.1


# ----------------------------------------------------------- closed-form physics


@pytest.mark.parametrize("h", [0.001, 0.01, 0.05])
def test_step_response_matches_the_exponential_at_any_step(chair_fmu: Path, h: float) -> None:
    v_cmd, w_cmd = 0.4, 0.5
    with ChairModel(chair_fmu) as model:
        model.set_inputs(v_cmd, w_cmd)
        states = run(model, 3.0, h)
    for s in states:
        assert s.v == pytest.approx(v_cmd * -math.expm1(-s.t / DEFAULTS["tau_v"]), abs=1e-13)
        assert s.w == pytest.approx(w_cmd * -math.expm1(-s.t / DEFAULTS["tau_w"]), abs=1e-13)
        # Heading is the exact integral of w.
        tau = DEFAULTS["tau_w"]
        heading = w_cmd * (s.t - tau * -math.expm1(-s.t / tau))
        assert s.heading == pytest.approx(heading, abs=1e-12)


def test_velocities_do_not_depend_on_the_step_size(chair_fmu: Path) -> None:
    finals = []
    for h in (0.001, 0.01, 0.05):
        with ChairModel(chair_fmu) as model:
            model.set_inputs(0.5, -0.4)
            run(model, 1.0, h)
            model.set_inputs(-0.2, 0.6)  # a reversal request: brakes, then drives back
            finals.append(run(model, 2.0, h)[-1])
    for other in finals[1:]:
        assert other.v == pytest.approx(finals[0].v, abs=1e-12)
        assert other.w == pytest.approx(finals[0].w, abs=1e-12)
        assert other.heading == pytest.approx(finals[0].heading, abs=1e-12)
        # Position: arcs of the substep's mean velocities, second order in the substep.
        assert math.hypot(other.x - finals[0].x, other.y - finals[0].y) < 1e-6


def test_constant_velocities_trace_a_circle_of_radius_v_over_w(chair_fmu: Path) -> None:
    v_cmd, w_cmd = 0.4, 0.5
    radius = v_cmd / w_cmd
    with ChairModel(chair_fmu, parameters={"tau_v": 0.05, "tau_w": 0.05}) as model:
        model.set_inputs(v_cmd, w_cmd)
        settled = run(model, 2.0, 0.01)[-1]  # 40 time constants: e^-40 from the command
        assert settled.v == pytest.approx(v_cmd, abs=1e-12)
        centre = (settled.x - radius * math.sin(settled.heading),
                  settled.y + radius * math.cos(settled.heading))
        period = 2 * math.pi / w_cmd
        lap = run(model, period, 0.01)
    for s in lap:
        assert math.hypot(s.x - centre[0], s.y - centre[1]) == pytest.approx(radius, abs=1e-9)
    assert lap[-1].heading - settled.heading == pytest.approx(w_cmd * round(period / 0.01) * 0.01)


@pytest.mark.parametrize(("v_cmd", "w_cmd"), [(1.0, 2.0), (-3.0, 0.5), (0.0, -5.0), (2.0, 0.0)])
def test_commands_outside_the_ellipse_are_scaled_onto_it(
    chair_fmu: Path, v_cmd: float, w_cmd: float
) -> None:
    v_max, w_max = DEFAULTS["v_max"], DEFAULTS["w_max"]
    scale = 1 / math.hypot(v_cmd / v_max, w_cmd / w_max)
    assert scale < 1
    with ChairModel(chair_fmu) as model:
        model.set_inputs(v_cmd, w_cmd)
        final = run(model, 15.0, 0.01)[-1]
    assert final.v == pytest.approx(v_cmd * scale, abs=1e-9)
    assert final.w == pytest.approx(w_cmd * scale, abs=1e-9)
    assert (final.v / v_max) ** 2 + (final.w / w_max) ** 2 == pytest.approx(1.0, abs=1e-8)


def test_commands_inside_the_ellipse_are_untouched(chair_fmu: Path) -> None:
    v_cmd, w_cmd = 0.54 * 0.6, 1.0 * 0.79  # radius 0.992
    with ChairModel(chair_fmu) as model:
        model.set_inputs(v_cmd, w_cmd)
        final = run(model, 15.0, 0.01)[-1]
    assert final.v == pytest.approx(v_cmd, abs=1e-9)
    assert final.w == pytest.approx(w_cmd, abs=1e-9)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_reversal_brakes_as_a_released_joystick_before_moving_the_other_way(
    chair_fmu: Path, direction: float
) -> None:
    tau, v_stop = DEFAULTS["tau_v"], DEFAULTS["v_stop"]
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.5 * direction, 0.0)
        v0 = run(model, 5.0, 0.01)[-1].v
        model.set_inputs(-0.3 * direction, 0.8)  # back up and turn: both ignored while braking
        assert model.reversal_braking
        t0 = model.time
        t_stop = tau * math.log(abs(v0) / v_stop)  # free decay down to the stop threshold
        states = run(model, 4.0, 0.01)
        assert not model.reversal_braking
    braking = [s for s in states if s.t - t0 <= t_stop]
    assert len(braking) > 100
    for s in braking:
        assert s.v == pytest.approx(v0 * math.exp(-(s.t - t0) / tau), abs=1e-12)
        assert s.w == 0.0
    after = [s for s in states if s.t - t0 > t_stop]
    # From the threshold on the request applies: the lag from +-v_stop towards the command.
    for s in after:
        dt = s.t - t0 - t_stop
        v_expected = -0.3 * direction + (v_stop * direction + 0.3 * direction) * math.exp(-dt / tau)
        assert s.v == pytest.approx(v_expected, abs=1e-12)
    assert after[-1].v * direction < -0.25
    assert after[-1].w > 0.5


def test_a_reversal_request_below_the_stop_threshold_applies_at_once(chair_fmu: Path) -> None:
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.01, 0.0)  # creep forward, below v_stop
        run(model, 3.0, 0.01)
        model.set_inputs(-0.3, 0.0)
        s = model.do_step(0.01)
        assert not model.reversal_braking
    assert s.v < 0.01 - 0.005  # already heading towards -0.3


def test_zero_command_stays_put_with_the_brake_engaged(chair_fmu: Path) -> None:
    with ChairModel(chair_fmu, parameters={"x0": 1.5, "y0": -2.0, "heading0": 0.7}) as model:
        assert model.brake_engaged
        states = run(model, 10.0, 0.01)
        assert model.brake_engaged
    for s in states:
        assert (s.x, s.y, s.heading, s.v, s.w) == (1.5, -2.0, 0.7, 0.0, 0.0)
        assert s.omega_left == 0.0 and s.omega_right == 0.0


def test_release_brings_the_chair_to_rest_and_engages_the_brake(chair_fmu: Path) -> None:
    tau, v_stop = DEFAULTS["tau_v"], DEFAULTS["v_stop"]
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.5, 0.0)
        v0 = run(model, 5.0, 0.01)[-1].v
        model.set_inputs(0.0, 0.0)
        t0 = model.time
        states = run(model, 5.0, 0.01)
        assert model.brake_engaged
    t_hold = tau * math.log(v0 / v_stop)
    for s in states:
        if s.t - t0 < t_hold:
            assert s.v == pytest.approx(v0 * math.exp(-(s.t - t0) / tau), abs=1e-12)
        else:
            assert s.v == 0.0
    assert states[-1].x == states[-2].x


def test_slope_drift_without_a_holding_brake(chair_fmu: Path) -> None:
    slope = 0.1  # about 5.7 degrees, nose up: downhill is backwards
    drift = -DEFAULTS["tau_v"] * DEFAULTS["gravity_leak"] * G * math.sin(slope)
    with ChairModel(chair_fmu, parameters={"holding_brake": 0, "heading0": math.pi / 2}) as model:
        model.set_inputs(0.0, 0.0, slope)
        states = run(model, 10.0, 0.01)
        assert not model.brake_engaged
    final = states[-1]
    tau = DEFAULTS["tau_v"]
    assert final.v == pytest.approx(drift, rel=1e-6)
    # Heading +y, so rolling back is towards -y, by the integral of the lag.
    assert final.y == pytest.approx(drift * (final.t - tau * -math.expm1(-final.t / tau)),
                                    abs=1e-9)
    assert final.y < -0.05
    assert final.x == pytest.approx(0.0, abs=1e-12)
    for s in states:
        assert s.v == pytest.approx(drift * -math.expm1(-s.t / DEFAULTS["tau_v"]), abs=1e-12)


def test_slope_held_by_the_holding_brake_within_its_limit(chair_fmu: Path) -> None:
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.0, 0.0, 0.15)
        states = run(model, 10.0, 0.01)
        assert model.brake_engaged
    assert all(s.x == 0.0 and s.v == 0.0 for s in states)


def test_slope_steeper_than_the_brake_holds_makes_the_chair_drift(chair_fmu: Path) -> None:
    slope = -0.2  # nose down, steeper than brake_max_slope = 0.1745: rolls forward
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.0, 0.0, slope)
        final = run(model, 10.0, 0.01)[-1]
        assert not model.brake_engaged
    assert final.v == pytest.approx(
        -DEFAULTS["tau_v"] * DEFAULTS["gravity_leak"] * G * math.sin(slope), rel=1e-6
    )
    assert final.x > 0.15


def test_after_rolling_back_on_a_rated_slope_a_forward_request_drives_uphill(
    chair_fmu: Path,
) -> None:
    slope = 0.17  # just inside brake_max_slope; the brake is faulty here
    with ChairModel(chair_fmu, parameters={"holding_brake": 0}) as model:
        model.set_inputs(0.0, 0.0, slope)
        rolled = run(model, 5.0, 0.01)[-1]
        assert -DEFAULTS["v_stop"] < rolled.v < 0  # rolling back, but slower than v_stop
        model.set_inputs(0.3, 0.0, slope)
        assert not model.reversal_braking
        final = run(model, 5.0, 0.01)[-1]
    assert final.v > 0.25 and final.x > rolled.x


def test_on_a_slope_too_steep_to_hold_a_forward_request_is_a_reversal(chair_fmu: Path) -> None:
    slope = 0.3  # the unrejected pull backs the chair faster than v_stop (README: hazard)
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.0, 0.0, slope)
        rolled = run(model, 5.0, 0.01)[-1]
        assert rolled.v < -DEFAULTS["v_stop"]
        model.set_inputs(0.3, 0.0, slope)
        final = run(model, 5.0, 0.01)[-1]
        assert model.reversal_braking
    assert final.v == pytest.approx(rolled.v, abs=1e-4) and final.x < rolled.x


def test_driving_uphill_droops_by_the_unrejected_gravity(chair_fmu: Path) -> None:
    slope = 0.08
    droop = DEFAULTS["tau_v"] * DEFAULTS["gravity_leak"] * G * math.sin(slope)
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.4, 0.0, slope)
        final = run(model, 10.0, 0.01)[-1]
    assert final.v == pytest.approx(0.4 - droop, abs=1e-9)


def test_a_weak_motor_makes_the_chair_drift_to_its_side(chair_fmu: Path) -> None:
    b = DEFAULTS["wheel_base"]
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.4, 0.0)
        run(model, 1.0, 0.01)
        model.set_parameter("motor_gain_left", 0.8)  # fault injected mid-run
        final = run(model, 10.0, 0.01)[-1]
    assert final.v == pytest.approx(0.4 * (0.8 + 1.0) / 2, abs=1e-9)
    assert final.w == pytest.approx(0.4 * (1.0 - 0.8) / b, abs=1e-9)
    assert final.y > 0.5  # curved to the left (counter-clockwise)


def test_parameters_read_back_what_was_set(chair_fmu: Path) -> None:
    with ChairModel(chair_fmu, parameters={"tau_v": 0.7, "holding_brake": 0}) as model:
        assert model.get_parameter("tau_v") == 0.7
        assert model.get_parameter("holding_brake") == 0.0
        assert model.get_parameter("w_max") == model.defaults["w_max"]
        model.set_parameter("motor_gain_right", 0.9)
        assert model.get_parameter("motor_gain_right") == 0.9
        with pytest.raises(ValueError, match="unknown parameter 'x'"):
            model.get_parameter("x")


def test_wheel_speeds_follow_from_v_and_w(chair_fmu: Path) -> None:
    b, r = DEFAULTS["wheel_base"], DEFAULTS["wheel_radius"]
    with ChairModel(chair_fmu) as model:
        model.set_inputs(0.3, -0.7)
        for s in run(model, 2.0, 0.01):
            assert s.omega_left == pytest.approx((s.v - s.w * b / 2) / r)
            assert s.omega_right == pytest.approx((s.v + s.w * b / 2) / r)
    assert s.omega_left > s.omega_right  # turning clockwise: the left wheel is outside


# -------------------------------------------------------- instances and lifecycle


def _trajectory(model: ChairModel, commands: list[tuple[float, float]]) -> list[ChairState]:
    out = []
    for v_cmd, w_cmd in commands:
        model.set_inputs(v_cmd, w_cmd)
        out.extend(run(model, 0.5, 0.01))
    return out


COMMANDS_A = [(0.4, 0.2), (0.0, 0.0), (-0.3, -0.5), (0.5, 0.9)]
COMMANDS_B = [(-0.2, 0.4), (0.5, 0.0), (0.0, 1.0), (0.3, -0.3)]


def test_two_instances_are_independent(chair_fmu: Path) -> None:
    with ChairModel(chair_fmu, instance_name="solo_a") as solo_a:
        expected_a = _trajectory(solo_a, COMMANDS_A)
    with ChairModel(chair_fmu, instance_name="solo_b", parameters={"tau_v": 0.2}) as solo_b:
        expected_b = _trajectory(solo_b, COMMANDS_B)
    with (
        ChairModel(chair_fmu, instance_name="a") as a,
        ChairModel(chair_fmu, instance_name="b", parameters={"tau_v": 0.2}) as b,
    ):
        got_a, got_b = [], []
        for (va, wa), (vb, wb) in zip(COMMANDS_A, COMMANDS_B, strict=True):
            a.set_inputs(va, wa)
            b.set_inputs(vb, wb)
            for _ in range(50):  # interleaved step by step
                got_a.append(a.do_step(0.01))
                got_b.append(b.do_step(0.01))
    assert got_a == expected_a
    assert got_b == expected_b


def test_reset_and_reinstantiation_reproduce_the_run(chair_fmu: Path) -> None:
    model = ChairModel(chair_fmu, parameters={"x0": 1.0, "heading0": 0.3})
    first = _trajectory(model, COMMANDS_A)
    model.set_parameter("tau_w", 0.9)  # a mid-run change does not survive reset
    initial = model.reset()
    assert initial == ChairState(0.0, 1.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0)
    second = _trajectory(model, COMMANDS_A)
    model.terminate()
    model.terminate()  # idempotent
    with pytest.raises(RuntimeError, match="terminated"):
        model.do_step(0.01)
    with ChairModel(chair_fmu, parameters={"x0": 1.0, "heading0": 0.3}) as fresh:
        third = _trajectory(fresh, COMMANDS_A)
    assert first == second == third


def test_reset_with_new_parameters(chair_fmu: Path) -> None:
    with ChairModel(chair_fmu) as model:
        _trajectory(model, COMMANDS_A)
        s = model.reset({"y0": 4.0, "v_max": 0.3})
        assert (s.t, s.x, s.y) == (0.0, 0.0, 4.0)
        model.set_inputs(1.0, 0.0)
        assert run(model, 10.0, 0.01)[-1].v == pytest.approx(0.3, abs=1e-8)


def test_fmu_state_can_be_saved_and_restored(raw: RawInstance) -> None:
    raw.set(v_cmd=0.4, w_cmd=0.3)
    for _ in range(30):
        raw.step(0.01)
    saved = raw.fmu.getFMUState()
    serialized = raw.fmu.serializeFMUState(saved)
    for _ in range(50):
        raw.step(0.01)
    after = raw.get("x", "y", "heading", "v", "w")
    raw.fmu.setFMUState(saved)
    raw.t = 0.3
    for _ in range(50):
        raw.step(0.01)
    assert raw.get("x", "y", "heading", "v", "w") == after
    restored = raw.fmu.deserializeFMUState(serialized)
    raw.fmu.setFMUState(restored)
    assert raw.get("time")[0] == pytest.approx(0.3)
    raw.fmu.freeFMUState(restored)
    raw.fmu.freeFMUState(saved)


# ------------------------------------------------------------------ bad input


def _refused(raw: RawInstance, call, *args) -> str:
    before = len(raw.messages)
    with pytest.raises(FMICallException) as info:
        call(*args)
    assert info.value.status == fmi2Error
    new = raw.messages[before:]
    assert new, "the FMU logged nothing for a refused call"
    status, message = new[-1]
    assert status == fmi2Error
    return message


def test_bad_inputs_are_refused_and_the_instance_keeps_working(chair_fmu: Path) -> None:
    good = RawInstance(chair_fmu, "good")
    bad = RawInstance(chair_fmu, "bad")
    try:
        for inst in (good, bad):
            inst.set(v_cmd=0.4, w_cmd=0.2)
            for _ in range(20):
                inst.step(0.01)
        vr = bad.vr
        assert "v_cmd" in _refused(bad, bad.fmu.setReal, [vr["v_cmd"]], [math.nan])
        assert "w_cmd" in _refused(bad, bad.fmu.setReal, [vr["w_cmd"]], [math.inf])
        assert "slope" in _refused(bad, bad.fmu.setReal, [vr["slope"]], [-math.inf])
        assert "tau_v" in _refused(bad, bad.fmu.setReal, [vr["tau_v"]], [0.0])
        # A refused multi-value call changes none of its values.
        assert "slope" in _refused(
            bad, bad.fmu.setReal, [vr["v_cmd"], vr["slope"]], [-0.5, math.nan]
        )
        assert "999" in _refused(bad, bad.fmu.setReal, [999], [1.0])
        assert "999" in _refused(bad, bad.fmu.getReal, [999])
        assert "999" in _refused(bad, bad.fmu.getBoolean, [999])
        assert "999" in _refused(bad, bad.fmu.setInteger, [999], [1])
        assert "output" in _refused(bad, bad.fmu.setReal, [vr["x"]], [3.0])
        assert "fixed" in _refused(bad, bad.fmu.setReal, [vr["x0"]], [3.0])
        for h in (0.0, -0.01, math.nan, math.inf):
            assert "communicationStepSize" in _refused(bad, bad.fmu.doStep, bad.t, h)
        assert "currentCommunicationPoint" in _refused(bad, bad.fmu.doStep, bad.t + 1.0, 0.01)
        names = ("time", "x", "y", "heading", "v", "w", "omega_left", "omega_right")
        assert bad.get(*names) == good.get(*names)
        for inst in (good, bad):
            inst.set(v_cmd=-0.2, w_cmd=-0.6)
            for _ in range(100):
                inst.step(0.01)
        assert bad.get(*names) == good.get(*names)
    finally:
        good.close()
        bad.close()


def test_wrong_guid_is_refused_with_a_message(chair_fmu: Path) -> None:
    inst = RawInstance(chair_fmu, "guid")
    try:
        other = FMU2Slave(
            guid="{00000000-0000-0000-0000-000000000000}",
            unzipDirectory=inst.unzip,
            modelIdentifier=inst.md.coSimulation.modelIdentifier,
            instanceName="wrong",
        )
        with pytest.raises(Exception, match="instantiate"):
            other.instantiate(callbacks=inst.callbacks)
        assert any("GUID" in m for _, m in inst.messages)
        other.freeLibrary()
    finally:
        inst.close()


def test_wrapper_errors_name_the_field_and_the_fix(chair_fmu: Path, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="run `make`"):
        ChairModel(tmp_path / "missing.fmu")
    with pytest.raises(ValueError, match="'tau_x'"):
        ChairModel(chair_fmu, parameters={"tau_x": 1.0})
    with pytest.raises(ValueError, match=r"tau_v.*range"):
        ChairModel(chair_fmu, parameters={"tau_v": -1.0})
    with ChairModel(chair_fmu) as model:
        with pytest.raises(ValueError, match="v_cmd"):
            model.set_inputs(math.nan, 0.0)
        with pytest.raises(ValueError, match=r"wheel_base.*range"):
            model.set_parameter("wheel_base", -1.0)
        with pytest.raises(ValueError, match="unknown parameter 'v'"):
            model.set_parameter("v", 1.0)  # an output, not a parameter
        with pytest.raises(ValueError, match=r"heading0.*fixed"):
            model.set_parameter("heading0", 1.0)
        with pytest.raises(ValueError, match="communicationStepSize"):
            model.do_step(-0.01)
        with pytest.raises(ValueError, match="'tau_v' must be a number"):
            model.set_parameter("tau_v", "fast")  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="'holding_brake' is a Boolean"):
            model.set_parameter("holding_brake", math.nan)
        model.set_inputs(0.2, 0.0)
        s = model.do_step(0.01)
    assert s.t == pytest.approx(0.01) and s.v > 0


def test_perf_fmu_prints_its_figures(chair_fmu: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from argparse import Namespace

    from hilbench.perf.fmu import main

    assert main(Namespace(seconds=0.05)) == 0
    out = capsys.readouterr().out
    for label in ("fmpy", "ctypes", "ChairModel.do_step", "median us", "p99 us",
                  "sim s / wall s", "fmpy / bare ctypes"):
        assert label in out
