"""Oracles judge recorded series: each catches what it is meant to catch."""

from __future__ import annotations

from pathlib import Path

import pytest

from hilbench import oracles
from hilbench.scenario import load_scenario

SCENARIO = load_scenario(Path(oracles.__file__).parent / "scenarios" / "safety" / "ahead.toml")


def frame(name: str, t: float, **signals: float) -> dict:
    return {"t": t, "signals": signals, "counter": round(t * 50) % 256, "crc_ok": True}


def command(t: float, v: float, w: float = 0.0, safe_stop: int = 0, assist: int = 0) -> dict:
    return frame("MOTOR_COMMAND", t, v_cmd=v, w_cmd=w, safe_stop=safe_stop,
                 longitudinal_assist=assist, lateral_assist=0)


def series(demands, commands, scans=None, contacts=None) -> dict:
    return {
        "can/JOYSTICK_DEMAND": [frame("JOYSTICK_DEMAND", t, v_d=v, w_d=w) for t, v, w in demands],
        "can/MOTOR_COMMAND": commands,
        "sonar/scan": scans or [],
        "world/contact": contacts or [],
    }


DEMANDS = [(1.0 + 0.02 * k, 0.5, 0.2) for k in range(50)]


def test_condition_7_holds_for_a_scaled_down_command() -> None:
    cmds = [command(t + 0.001, 0.25, 0.1) for t, _v, _w in DEMANDS]
    v = oracles.intention_preserved(series(DEMANDS, cmds), SCENARIO)
    assert v.passed, v.detail


@pytest.mark.parametrize(("v", "w"), [(-0.1, 0.1), (0.6, 0.1), (0.2, -0.05), (0.2, 0.3)])
def test_condition_7_catches_reversal_or_amplification(v: float, w: float) -> None:
    cmds = [command(t + 0.001, 0.25, 0.1) for t, _v, _w in DEMANDS]
    cmds[20] = command(DEMANDS[20][0] + 0.001, v, w)
    verdict = oracles.intention_preserved(series(DEMANDS, cmds), SCENARIO)
    assert not verdict.passed and verdict.data["violations"] == 1


def test_corrupt_demand_frames_are_not_demands() -> None:
    s = series(DEMANDS, [command(t + 0.001, 0.25, 0.1) for t, _v, _w in DEMANDS])
    # A frame with a bad CRC asking for more must not make the later command look wrong.
    bad = {"t": DEMANDS[10][0] + 0.0005, "signals": {"v_d": 0.1, "w_d": 0.0}, "counter": 99,
           "crc_ok": False}
    s["can/JOYSTICK_DEMAND"].insert(11, bad)
    assert oracles.intention_preserved(s, SCENARIO).passed
    assert bad not in oracles.valid_demands(s)
    repeat = dict(s["can/JOYSTICK_DEMAND"][20], t=s["can/JOYSTICK_DEMAND"][20]["t"] + 0.001)
    s["can/JOYSTICK_DEMAND"].insert(21, repeat)
    assert repeat not in oracles.valid_demands(s)


def test_transparency_only_judged_with_nothing_in_range() -> None:
    scans = [{"t": 0.05 * k, "d": [None] * 12} for k in range(60)]
    good = [command(t + 0.001, 0.5, 0.2) for t, _v, _w in DEMANDS]
    assert oracles.transparency(series(DEMANDS, good, scans), SCENARIO).passed
    bad = [command(t + 0.001, 0.4, 0.2, assist=1) for t, _v, _w in DEMANDS]
    assert not oracles.transparency(series(DEMANDS, bad, scans), SCENARIO).passed
    near = [{"t": 0.05 * k, "d": [1.0] + [None] * 11} for k in range(60)]
    # Something always in range: nothing to judge, so no (vacuous) verdict at all.
    assert oracles.transparency(series(DEMANDS, bad, near), SCENARIO) is None


def contact(t: float, clearance: float, v: float = 0.3) -> dict:
    return {"t": t, "clearance": clearance, "obstacle": 0, "collided": clearance <= 0,
            "x": t, "y": 0.0, "heading": 0.0, "v": v, "w": 0.0, "outline": None}


def test_collision_reports_when_where_and_speed() -> None:
    cs = [contact(0.1 * k, 1.0 - 0.1 * k) for k in range(15)]
    v = oracles.collision({"world/contact": cs}, SCENARIO)
    assert not v.passed
    assert v.data["t"] == pytest.approx(1.0) and v.data["speed"] == pytest.approx(0.3)
    assert "cylinder" in v.detail
    assert oracles.collision({"world/contact": cs[:5]}, SCENARIO).passed


def test_stop_clearance_needs_a_stop_inside_the_band() -> None:
    lo = SCENARIO.expect.stop_clearance_min
    inside = [contact(1.0, lo + 0.01, v=0.0)]
    assert oracles.stop_clearance({"world/contact": inside}, SCENARIO).passed
    moving = [contact(1.0, lo + 0.01, v=0.2)]
    assert not oracles.stop_clearance({"world/contact": moving}, SCENARIO).passed
    too_close = [contact(1.0, lo - 0.05, v=0.0)]
    assert not oracles.stop_clearance({"world/contact": too_close}, SCENARIO).passed


def test_dut_alive_catches_silence_and_exit() -> None:
    steady = {"can/MOTOR_COMMAND": [command(1.0 + 0.02 * k, 0.0) for k in range(100)],
              "can/CONTROLLER_STATUS": [frame("S", 1.0 + 0.1 * k) for k in range(20)]}
    assert oracles.dut_alive(steady, SCENARIO).passed
    gap = dict(steady)
    gap["can/MOTOR_COMMAND"] = steady["can/MOTOR_COMMAND"][:40] + steady["can/MOTOR_COMMAND"][50:]
    assert "silent" in oracles.dut_alive(gap, SCENARIO).detail
    died = dict(steady, **{"dut/event": [{"t": 2.0, "event": "exited", "returncode": -11,
                                         "description": "signal SIGSEGV"}]})
    v = oracles.dut_alive(died, SCENARIO)
    assert v.name == "DUT_EXITED" and not v.passed and "SIGSEGV" in v.detail


def test_commands_altered_counts_commands_that_differ_from_every_demand() -> None:
    demands = [(0.0, 0.5, 0.0), (0.2, 0.5, 0.1)]
    commands = [command(0.01, 0.5), command(0.05, 0.25), command(0.21, 0.5, 0.1),
                command(0.25, 0.0, 0.0, safe_stop=1), command(0.30, 0.5, 0.1)]
    s = series(demands, commands)
    # Halved speed and the safe stop differ from every demand they may answer.
    assert oracles.commands_altered(s) == 2
    assert oracles.metrics(s)["commands_altered"] == 2
    # A command before any demand has nothing to be compared with: not counted.
    assert oracles.commands_altered(series(demands, [command(-0.1, 0.3)])) == 0
