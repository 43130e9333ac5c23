"""Scenario files: the built-ins load, and every kind of bad input names its field."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hilbench.scenario import ScenarioError, builtin_scenarios, discover, load_scenario
from hilbench.world.geometry import Circle, Polygon, Segment

GOOD = """
description = "demo"
duration = 12.5
seed = 3
[chair]
x = 1.0
heading_deg = 90
[chair.parameters]
tau_v = 0.4
[world]
obstacles = [
  { type = "circle", x = 3, y = 0, radius = 0.5, name = "c" },
  { type = "wall", from = [0, 2], to = [5, 2], thickness = 0.1 },
  { type = "polygon", points = [[0, -2], [1, -2], [1, -3]] },
]
[driver]
model = "keypress"
timeline = [{ t = 0.0, keys = "up" }]
[expect]
min_clearance = 0.2
stop_clearance = { min = 0.3, max = 0.6 }
goal = { x = 4, y = 0, radius = 0.5, within = 10 }
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def test_builtin_scenarios_all_load() -> None:
    paths = builtin_scenarios()
    names = {p.stem for p in paths}
    assert {"ahead", "behind", "front_left", "front_right", "rear_left", "rear_right"} <= names
    for p in paths:
        load_scenario(p)


def test_good_file_parses_every_section(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, GOOD))
    assert s.name == "s" and s.duration == 12.5 and s.seed == 3
    assert s.chair.x == 1.0 and math.isclose(s.chair.heading, math.pi / 2)
    assert s.chair.parameters == {"tau_v": 0.4}
    assert isinstance(s.obstacles[0], Circle) and s.obstacles[0].radius == 0.5
    assert isinstance(s.obstacles[1], Segment) and s.obstacles[1].thickness == 0.1
    assert isinstance(s.obstacles[2], Polygon) and len(s.obstacles[2].points) == 3
    assert s.expect.stop_clearance_min == 0.3 and s.expect.stop_clearance_max == 0.6
    assert s.expect.goal is not None and s.expect.goal.within == 10


@pytest.mark.parametrize(
    ("edit", "field", "words"),
    [
        (("duration = 12.5", "duration = -1"), "duration", "> 0"),
        (("duration = 12.5", ""), "duration", "required"),
        (("seed = 3", "seed = -1"), "seed", "integer >= 0"),
        (("seed = 3", "seed = 1.5"), "seed", "integer >= 0"),
        (('radius = 0.5, name = "c"', 'radius = "big"'), "world.obstacles[0].radius", "number"),
        (('type = "circle"', 'type = "blob"'), "world.obstacles[0].type", "circle"),
        (("from = [0, 2]", "from = [0]"), "world.obstacles[1].from", "[x, y]"),
        (("tau_v = 0.4", "tau_v = true"), "chair.parameters.tau_v", "number"),
        (("heading_deg = 90", "headin = 90"), "chair.headin", "unknown key"),
        (('keys = "up"', 'keys = "jump"'), "driver.timeline[0].keys", "jump"),
        (("min_clearance = 0.2", "min_clearance = 0.2\nspeedy = true"), "expect.speedy",
         "unknown"),
    ],
)
def test_bad_input_names_file_and_field(tmp_path: Path, edit, field: str, words: str) -> None:
    old, new = edit
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert str(path) in msg and field in msg and words in msg, msg


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(write(tmp_path, "duration = = 3"))
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.toml")


def test_discover_expands_folders_and_builtin_names(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "x.toml").write_text(GOOD)
    (tmp_path / "a" / "y.toml").write_text(GOOD)
    assert [p.name for p in discover([tmp_path / "a"])] == ["x.toml", "y.toml"]
    assert len(discover(["safety"])) == 6
    with pytest.raises(ScenarioError, match="no such file or folder"):
        discover([tmp_path / "missing"])


FAST_CHAIR = """
duration = 2
[chair.parameters]
v_max = {v_max}
[driver]
model = "keypress"
v_key = 0.9
timeline = [{{ t = 0.0, keys = "up" }}]
"""


def test_driver_is_checked_against_this_scenarios_chair(tmp_path: Path) -> None:
    # v_key 0.9 m/s is outside the default chair's 0.54 m/s ellipse but inside a faster one.
    assert load_scenario(write(tmp_path, FAST_CHAIR.format(v_max=1.0))).chair.parameters == {
        "v_max": 1.0}
    with pytest.raises(ScenarioError, match=r"driver\.v_key.*<= 0\.6"):
        load_scenario(write(tmp_path, FAST_CHAIR.format(v_max=0.6)))
    with pytest.raises(ScenarioError, match=r"chair\.parameters"):
        load_scenario(write(tmp_path, FAST_CHAIR.format(v_max=-1.0)))
