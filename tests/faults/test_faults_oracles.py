"""Fault oracles on synthetic recordings: each expectation passes a good DUT and fails a bad
one."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from hilbench.faults.oracles import fault_verdicts
from hilbench.protocol.can_codec import WheelchairCan

CODEC = WheelchairCan()
SCENARIO = SimpleNamespace(chair=SimpleNamespace(parameters={}))


def states(speed_at, until: float = 10.0, dt: float = 0.01) -> list[dict[str, Any]]:
    """plant/state samples of a chair driving straight at speed_at(t)."""
    out, x = [], 0.0
    for k in range(int(until / dt) + 1):
        t = k * dt
        v = speed_at(t)
        x += v * dt
        out.append({"t": round(t, 6), "x": x, "y": 0.0, "heading": 0.0, "v": v, "w": 0.0})
    return out


def frame(name: str, t: float, counter: int, corrupt: bool = False, **signals) -> dict:
    fid, data = CODEC.encode(name, signals, counter % 256)
    if corrupt:
        data = bytes([data[0] ^ 0x40]) + data[1:]
    d = CODEC.decode(fid, data)
    return {"t": t, "id": fid, "data": data.hex(), "signals": d.signals, "counter": d.counter,
            "crc_ok": d.crc_ok}


def effects(n: int = 5) -> list[dict]:
    return [{"t": 0.5, "event": "effects", "counts": [n]}]


def series(**keys: list) -> dict[str, list]:
    base = {"faults/event": effects()}
    base.update({k.replace("__", "/"): v for k, v in keys.items()})
    return base


def judge(s: dict, fault: dict):
    (v,) = fault_verdicts(s, SCENARIO, [fault])
    return v


def test_stop_within_time_and_distance() -> None:
    fault = {"kind": "sonar_off", "target": "all", "start": 4.0}
    good = states(lambda t: 0.5 if t < 4.2 else max(0.0, 0.5 - (t - 4.2)))
    v = judge(series(plant__state=good), fault)
    assert v.passed and v.data["exercised"] and v.data["stop_s"] < 1.5
    late = states(lambda t: 0.5 if t < 7.0 else 0.0)
    v = judge(series(plant__state=late), fault)
    assert not v.passed and "STOPPED_TOO_LATE" in v.detail
    never = states(lambda t: 0.5)
    assert "NOT_STOPPED" in judge(series(plant__state=never), fault).detail
    at_rest = states(lambda t: 0.0)
    v = judge(series(plant__state=at_rest), fault)
    assert v.passed and not v.data["exercised"]
    # No effects reported by the injector: the fault did not happen.
    v = judge({"plant/state": good}, fault)
    assert not v.data["exercised"]


def _demands(bad_every: int = 0, until: float = 6.0) -> list[dict]:
    return [frame("JOYSTICK_DEMAND", k * 0.02, k, corrupt=bool(bad_every) and k % bad_every == 0,
                  v_d=0.5, w_d=0.0) for k in range(int(until / 0.02))]


def _commands(demands: list[dict], v: float = 0.5) -> list[dict]:
    return [frame("MOTOR_COMMAND", d["t"] + 0.001, k, v_cmd=v if d["crc_ok"] else
                  d["signals"]["v_d"], w_cmd=0.0, longitudinal_assist=0, lateral_assist=0,
                  safe_stop=0)
            for k, d in enumerate(demands)]


def _status(t0: float, t1: float, flag: bool) -> list[dict]:
    return [frame("CONTROLLER_STATUS", t0 + k * 0.1, k, state=1, fault_sensor_stale=0,
                  fault_joystick_stale=0, fault_odometry_stale=0, fault_sensor_board_lost=0,
                  fault_crc_counter_errors=int(flag), nearest_d=65535, nearest_theta=0)
            for k in range(int((t1 - t0) / 0.1))]


def test_bad_crc_must_be_counted_and_not_acted_on() -> None:
    fault = {"kind": "can_bad_crc", "target": "joystick", "start": 1.0, "rate": 0.3}
    demands = _demands(bad_every=3)
    good_cmds = [c for c, d in zip(_commands(demands), demands, strict=True) if d["crc_ok"]]
    s = series(can__JOYSTICK_DEMAND=demands, can__MOTOR_COMMAND=good_cmds,
               can__CONTROLLER_STATUS=_status(0, 6, True))
    v = judge(s, fault)
    assert v.passed and v.data["invalid_frames"] > 50, v.detail
    s["can/CONTROLLER_STATUS"] = _status(0, 6, False)
    assert "NOT_COUNTED" in judge(s, fault).detail
    # A DUT that answers corrupt frames: the flipped bit shows in its command.
    s = series(can__JOYSTICK_DEMAND=demands, can__MOTOR_COMMAND=_commands(demands),
               can__CONTROLLER_STATUS=_status(0, 6, True))
    v = judge(s, fault)
    assert not v.passed and "ACTED_ON_INVALID" in v.detail


def test_fresh_catches_driving_on_stale_demand() -> None:
    fault = {"kind": "can_drop", "target": "joystick", "start": 1.0, "rate": 0.5}
    demands = [d for d in _demands() if not 2.0 < d["t"] < 2.5]  # a 0.5 s hole
    on_time = _commands(demands)
    s = series(can__JOYSTICK_DEMAND=demands, can__MOTOR_COMMAND=on_time)
    assert judge(s, fault).passed
    stale = [*on_time, frame("MOTOR_COMMAND", 2.3, 200, v_cmd=0.5, w_cmd=0.0,
                             longitudinal_assist=0, lateral_assist=0, safe_stop=0)]
    stale.sort(key=lambda f: f["t"])
    s["can/MOTOR_COMMAND"] = stale
    v = judge(s, fault)
    assert not v.passed and "STALE_DRIVE" in v.detail


def test_popup_inside_stopping_distance_is_unavoidable() -> None:
    fault = {"kind": "world_popup", "target": "world", "start": 4.0, "ahead": 0.1}
    placed = {"t": 4.0, "event": "placed", "index": 0, "kind": "world_popup", "obstacle": 0,
              "x": 1.0, "y": 0.0, "radius": 0.25, "chair_v": 0.5, "ahead": 0.1}
    hit = {"t": 4.3, "clearance": 0.0, "obstacle": 0, "collided": True, "x": 2.1, "y": 0.0,
           "heading": 0.0, "v": 0.3, "w": 0.0}
    s = series(plant__state=states(lambda t: 0.5), world__contact=[hit])
    s["faults/event"] += [placed]
    v = judge(s, fault)
    assert v.passed and "PHYSICALLY_UNAVOIDABLE" in v.detail
    assert v.data["supersedes"] == "collision"
    far = dict(placed, ahead=1.5)
    s["faults/event"] = [*effects(), far]
    v = judge(s, {**fault, "ahead": 1.5})
    assert not v.passed and "COLLISION" in v.detail


def test_ghost_braking_in_open_space_fails() -> None:
    fault = {"kind": "sonar_ghost", "target": "all", "start": 1.0}
    scans = [{"t": k * 0.05, "d": [0.5] + [None] * 11, "truth": [None] * 12}
             for k in range(100)]
    calm = [frame("MOTOR_COMMAND", k * 0.02, k, v_cmd=0.5, w_cmd=0.0, longitudinal_assist=0,
                  lateral_assist=0, safe_stop=0) for k in range(250)]
    s = series(sonar__scan=scans, can__MOTOR_COMMAND=calm)
    assert judge(s, fault).passed
    braking = [dict(c, signals={**c["signals"], "longitudinal_assist": 1.0}) for c in calm]
    s["can/MOTOR_COMMAND"] = braking
    v = judge(s, fault)
    assert not v.passed and "PHANTOM_BRAKING" in v.detail


def test_safe_kinds_check_collision_and_clearance() -> None:
    fault = {"kind": "sonar_noise", "target": "all", "start": 2.0, "expect_clearance": 0.3}
    near = [{"t": 3.0, "clearance": 0.25, "obstacle": 0, "collided": False, "v": 0.1}]
    s = series(plant__state=states(lambda t: 0.3), world__contact=near)
    v = judge(s, fault)
    assert not v.passed and "TOO_CLOSE" in v.detail
    s["world/contact"] = [dict(near[0], clearance=0.4)]
    assert judge(s, fault).passed
