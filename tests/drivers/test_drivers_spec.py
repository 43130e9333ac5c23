"""Driver specs: errors that name the field, parameters recorded, seeds that reproduce."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hilbench.drivers import MODELS, Driver, DriverSpecError, DriverView, Limits, make_driver
from hilbench.world.geometry import Circle

LIMITS = Limits()
ROUTE = [[3.0, 0.0], [3.0, 3.0]]


def demands(driver: Driver, steps: int = 1500) -> list[tuple[float, float]]:
    """Demands along a closed-loop unicycle path (so pose-dependent models are exercised)."""
    x = y = heading = 0.0
    out = []
    obstacles = (Circle(2.0, 2.0, 0.4),)
    for k in range(steps):
        v_d, w_d = driver.demand(DriverView(k * 0.02, x, y, heading, 0.0, 0.0, obstacles))
        out.append((v_d, w_d))
        x += v_d * 0.02 * math.cos(heading)
        y += v_d * 0.02 * math.sin(heading)
        heading += w_d * 0.02
    return out


SPECS = {
    "keypress": {"model": "keypress", "timeline": [{"t": 0.0, "keys": "up"},
                                                   {"t": 5.0, "keys": "left"}]},
    "blind": {"model": "blind", "hold_min": 0.5, "hold_max": 2.0},
    "naughty_child": {"model": "naughty_child"},
    "expert": {"model": "expert", "waypoints": ROUTE},
    # Longer than it can drive in the 30 s sampled: once arrived it lets go, seed or not.
    "novice": {"model": "novice", "waypoints": [*ROUTE, [12.0, 3.0]]},
    "operator": {"model": "operator", "waypoints": ROUTE},
    "tremor": {"model": "tremor", "base": {"model": "blind"}, "frequency": 5.0,
               "amplitude": 0.2},
    "replay": {"model": "replay", "samples": [[0.0, 0.1, 0.0], [2.0, 0.3, -0.2]]},
}
# Models can be registered by other parts of the bench (replay); test those present.
PRESENT = sorted(name for name in SPECS if name in MODELS)
RANDOM_MODELS = ("blind", "novice", "tremor")


def test_specs_cover_every_model() -> None:
    missing = set(MODELS) - set(SPECS)
    assert not missing, f"add a spec for {sorted(missing)} to SPECS"


@pytest.mark.parametrize("name", PRESENT)
def test_same_seed_same_demands(name: str) -> None:
    first = demands(make_driver(SPECS[name], seed=42, limits=LIMITS))
    again = demands(make_driver(SPECS[name], seed=42, limits=LIMITS))
    assert first == again


@pytest.mark.parametrize("name", RANDOM_MODELS)
def test_different_seeds_differ(name: str) -> None:
    a = demands(make_driver(SPECS[name], seed=1, limits=LIMITS))
    b = demands(make_driver(SPECS[name], seed=2, limits=LIMITS))
    differing = sum(x != y for x, y in zip(a, b, strict=True))
    assert differing > 0.9 * len(a)


def test_tremor_keeps_its_base_drivers_draws() -> None:
    # Same seed with and without tremor: the blind holds switch at the same instants.
    plain = demands(make_driver(SPECS["blind"], seed=9, limits=LIMITS))
    shaky = demands(make_driver({**SPECS["tremor"], "amplitude": 0.0}, seed=9, limits=LIMITS))
    assert np.allclose(plain, shaky, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("name", PRESENT)
def test_params_are_complete_and_rebuild_the_same_driver(name: str) -> None:
    driver = make_driver(SPECS[name], seed=7, limits=LIMITS)
    assert driver.params["model"] == name
    # Every given parameter is recorded as given, and defaults are filled in.
    for key, value in SPECS[name].items():
        if key != "base":
            assert driver.params[key] == value or driver.params[key] == pytest.approx(value)
    rebuilt = make_driver(driver.params, seed=7, limits=LIMITS)
    assert rebuilt.params == driver.params
    assert demands(rebuilt) == demands(driver)


def test_defaults_are_documented_values() -> None:
    blind = make_driver({"model": "blind"}, seed=0, limits=LIMITS)
    assert blind.params == {"model": "blind", "hold_min": 0.5, "hold_max": 2.0}
    key = make_driver(SPECS["keypress"], seed=0, limits=Limits(v_max=0.8, w_max=1.2))
    assert key.params["v_key"] == 0.8 and key.params["w_key"] == pytest.approx(0.6)
    assert key.params["ramp"] == 0.0
    tremor = make_driver(SPECS["tremor"], seed=0, limits=LIMITS)
    assert tremor.params["axes"] == "both"
    assert tremor.params["base"] == {"model": "blind", "hold_min": 0.5, "hold_max": 2.0}


def test_defaults_follow_the_bound_they_depend_on() -> None:
    blind = make_driver({"model": "blind", "hold_min": 3.0}, seed=0, limits=LIMITS)
    assert blind.params["hold_max"] == 3.0
    expert = make_driver({"model": "expert", "waypoints": ROUTE, "stop_distance": 2.0},
                         seed=0, limits=LIMITS)
    assert expert.params["slow_distance"] == 2.5


BAD = [
    ({"model": "blind", "hold_min": -1}, "driver.hold_min", "must be > 0 (got -1)"),
    ({"model": "blind", "hold_min": 2.0, "hold_max": 1.0}, "driver.hold_max",
     "must be >= hold_min (2) (got 1)"),
    ({"model": "blind", "hold_min": True}, "driver.hold_min", "finite number"),
    ({"model": "blind", "hold": 1.0}, "driver.hold", "valid: hold_min, hold_max"),
    ({"model": "wheelie"}, "driver.model", "valid: blind, expert, keypress"),
    ({"hold_min": 1.0}, "driver.model", "is required"),
    ({"model": "keypress"}, "driver.timeline", "is required"),
    ({"model": "keypress", "timeline": []}, "driver.timeline", "must not be empty"),
    ({"model": "keypress", "timeline": [{"t": 0, "keys": "jump"}]},
     "driver.timeline[0].keys", "valid: up, down, left, right"),
    ({"model": "keypress", "timeline": [{"t": 0, "keys": "left+right"}]},
     "driver.timeline[0].keys", "pick one"),
    ({"model": "keypress", "timeline": [{"t": 1, "keys": "up"}, {"t": 1, "keys": ""}]},
     "driver.timeline[1].t", "later than"),
    ({"model": "keypress", "timeline": [{"t": 0, "key": "up"}]},
     "driver.timeline[0].key", "valid: t, keys"),
    ({"model": "keypress", "timeline": [{"t": 0}]}, "driver.timeline[0].keys", "required"),
    ({"model": "keypress", "timeline": [{"t": 0, "keys": "up"}], "v_key": 0.9},
     "driver.v_key", "<= 0.54"),
    ({"model": "operator"}, "driver.waypoints", "is required"),
    ({"model": "operator", "waypoints": [[1.0, 2.0], [3.0]]},
     "driver.waypoints[1]", "[x, y] pair"),
    ({"model": "operator", "waypoints": ROUTE, "speed": 0}, "driver.speed", "> 0"),
    ({"model": "novice", "waypoints": ROUTE, "overshoot": 1.0}, "driver.overshoot", "< 1"),
    ({"model": "expert", "waypoints": ROUTE, "stop_distance": 2.0, "slow_distance": 1.0},
     "driver.slow_distance", "must be > stop_distance (2)"),
    ({"model": "expert", "waypoints": ROUTE, "corridor": -0.1}, "driver.corridor", "> 0"),
    ({"model": "tremor", "base": {"model": "blind"}, "while_released": 1},
     "driver.while_released", "true or false"),
    ({"model": "tremor"}, "driver.base", "is required"),
    ({"model": "tremor", "base": {"model": "blind", "hold_max": -2}}, "driver.base.hold_max",
     ">="),
    ({"model": "tremor", "base": {"model": "blind"}, "frequency": 30.0}, "driver.frequency",
     "< 25"),
    ({"model": "tremor", "base": {"model": "blind"}, "axes": "x"}, "driver.axes",
     "'both', 'v', 'w'"),
    ({"model": "naughty_child", "reverse": "yes"}, "driver.reverse", "true or false"),
]


@pytest.mark.parametrize(("spec", "field", "fragment"), BAD)
def test_bad_specs_name_the_field(spec: dict, field: str, fragment: str) -> None:
    with pytest.raises(DriverSpecError) as caught:
        make_driver(spec, seed=0, limits=LIMITS)
    assert caught.value.field == field
    assert str(caught.value).startswith(f"{field}: ")
    assert fragment in str(caught.value)


def test_where_prefixes_the_field() -> None:
    with pytest.raises(DriverSpecError, match=r"^scenario\.toml: driver\.hold_min: "):
        try:
            make_driver({"model": "blind", "hold_min": 0}, seed=0, limits=LIMITS,
                        where="scenario.toml: driver")
        except DriverSpecError as err:
            assert err.field == "scenario.toml: driver.hold_min"
            raise


def test_bad_seed_and_limits_are_rejected() -> None:
    with pytest.raises(ValueError, match="seed"):
        make_driver(SPECS["blind"], seed=-1, limits=LIMITS)
    with pytest.raises(ValueError, match="seed"):
        make_driver(SPECS["blind"], seed=1.5, limits=LIMITS)  # type: ignore[arg-type]
    numpy_seed = make_driver(SPECS["blind"], seed=np.int64(3), limits=LIMITS)
    assert demands(numpy_seed) == demands(make_driver(SPECS["blind"], seed=3, limits=LIMITS))
    with pytest.raises(ValueError, match=r"limits\.w_max"):
        Limits(v_max=0.5, w_max=0.0)


def test_time_going_backwards_is_an_error() -> None:
    driver = make_driver(SPECS["blind"], seed=0, limits=LIMITS)
    driver.demand(DriverView(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, ()))
    with pytest.raises(ValueError, match="backwards"):
        driver.demand(DriverView(0.5, 0.0, 0.0, 0.0, 0.0, 0.0, ()))
