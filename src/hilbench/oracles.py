"""Oracles: the verdicts of one run (docs/design.md#verdicts), judged from what the recorder saw.

Each oracle reads the recorded series (key suffix -> samples in arrival
order) and returns a `Verdict`. They never look at the DUT's internals: only
at the bus, as a test engineer with a logic analyser would.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from hilbench import bus as keys
from hilbench.protocol.timing import LINK_LOSS_S, STATUS_SILENCE_S
from hilbench.scenario import Scenario

Series = Mapping[str, Sequence[Mapping[str, Any]]]

#: One least significant bit of the DBC's velocity signals, plus rounding.
VELOCITY_TOL = 0.0015
#: The controller needs a moment to see its first inputs before it may drive.
STARTUP_GRACE_S = 1.0
#: A chair slower than this counts as stopped.
STOPPED_V = 0.01


@dataclass
class Verdict:
    name: str
    passed: bool
    detail: str
    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _frames(series: Series, name: str) -> list[Mapping[str, Any]]:
    return [f for f in series.get(keys.CAN_FRAME.format(name=name), ()) if "signals" in f]


def valid_demands(series: Series) -> list[Mapping[str, Any]]:
    """JOYSTICK_DEMAND frames a correct DUT may act on: good CRC, counter not repeated."""
    out, last = [], None
    for f in _frames(series, "JOYSTICK_DEMAND"):
        if f.get("crc_ok", True) and f.get("counter") != last:
            out.append(f)
            last = f.get("counter")
    return out


def collision(series: Series, scenario: Scenario) -> Verdict:
    """The chair's outline never touched an obstacle (or did, if the scenario expects it)."""
    hits = [c for c in series.get(keys.WORLD_CONTACT, ()) if c["collided"]]
    expected = scenario.expect.collision
    if not hits:
        return Verdict("collision", not expected, "no collision" + (" (one was expected)"
                                                                     if expected else ""))
    first = hits[0]
    obstacle = scenario.obstacles[first["obstacle"]] if first["obstacle"] < len(
        scenario.obstacles) else None
    label = getattr(obstacle, "name", "") or f"obstacle {first['obstacle']}"
    detail = (f"COLLISION at t={first['t']:.2f} s with {label} at x={first['x']:.2f} "
              f"y={first['y']:.2f}, speed {abs(first['v']):.2f} m/s")
    return Verdict("collision", expected, detail, {
        "t": first["t"], "x": first["x"], "y": first["y"], "speed": abs(first["v"]),
        "obstacle": first["obstacle"], "outline": first.get("outline"),
        "contacts": len(hits)})


def min_clearance(series: Series, scenario: Scenario) -> Verdict:
    """The smallest outline-to-obstacle distance over the run."""
    contacts = series.get(keys.WORLD_CONTACT, ())
    if not contacts:
        return Verdict("min_clearance", True, "no obstacles in the world", {"min": None})
    low = min(contacts, key=lambda c: c["clearance"])
    need = scenario.expect.min_clearance
    ok = need is None or low["clearance"] >= need
    detail = f"minimum clearance {low['clearance']:.3f} m at t={low['t']:.2f} s"
    if need is not None:
        detail += f" (allowed minimum {need:.3f} m)"
    return Verdict("min_clearance", ok, detail, {"min": low["clearance"], "t": low["t"]})


def stop_clearance(series: Series, scenario: Scenario) -> Verdict | None:
    """Where the chair came to rest against the allowed band (the paper's 'stopped
    correctly at the minimum allowed distance')."""
    lo, hi = scenario.expect.stop_clearance_min, scenario.expect.stop_clearance_max
    if lo is None and hi is None:
        return None
    contacts = series.get(keys.WORLD_CONTACT, ())
    if not contacts:
        return Verdict("stop_clearance", False, "no contact data recorded")
    last = contacts[-1]
    stopped = abs(last["v"]) < STOPPED_V
    c = last["clearance"]
    ok = stopped and (lo is None or c >= lo) and (hi is None or c <= hi)
    band = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}] m"
    state = "stopped" if stopped else f"still moving at {last['v']:.3f} m/s"
    return Verdict("stop_clearance", ok, f"{state} at clearance {c:.3f} m, allowed {band}",
                   {"clearance": c, "v": last["v"], "stopped": stopped})


#: A command may answer any demand this recent (the DUT's input timeout).
ANSWER_WINDOW_S = 0.1


def _demand_before(demands: list[Mapping[str, Any]], times: list[float], t: float):
    """The demands a command at `t` may be answering: those of the last 100 ms, or else
    the latest before it (a keep-alive command repeats the last demand it acted on)."""
    i = bisect.bisect_right(times, t)
    j = bisect.bisect_left(times, t - ANSWER_WINDOW_S)
    if j < i:
        return demands[j:i]
    return demands[i - 1:i] if i > 0 else []


def _preserves(d: float, c: float) -> bool:
    # Condition (7): same sign as the demand (zero stays zero) and never larger.
    if abs(d) <= VELOCITY_TOL:
        return abs(c) <= VELOCITY_TOL
    return c * d >= -VELOCITY_TOL and abs(c) <= abs(d) + VELOCITY_TOL


def intention_preserved(series: Series, scenario: Scenario) -> Verdict:
    """Condition (7) on every MOTOR_COMMAND against the joystick demand it answers."""
    demands = valid_demands(series)
    times = [f["t"] for f in demands]
    commands = _frames(series, "MOTOR_COMMAND")
    bad = []
    for cmd in commands:
        cands = _demand_before(demands, times, cmd["t"])
        if not cands:
            continue
        s = cmd["signals"]
        if not any(_preserves(d["signals"]["v_d"], s["v_cmd"])
                   and _preserves(d["signals"]["w_d"], s["w_cmd"]) for d in cands):
            bad.append(cmd)
    if not commands:
        return Verdict("intention_preserved", False, "no MOTOR_COMMAND seen")
    if bad:
        b = bad[0]
        return Verdict("intention_preserved", False,
                       f"{len(bad)} of {len(commands)} commands break condition (7); first at "
                       f"t={b['t']:.3f} s: v_cmd={b['signals']['v_cmd']:.3f} "
                       f"w_cmd={b['signals']['w_cmd']:.3f}",
                       {"violations": len(bad), "commands": len(commands)})
    return Verdict("intention_preserved", True,
                   f"all {len(commands)} commands keep the driver's intention",
                   {"commands": len(commands)})


def transparency(series: Series, scenario: Scenario) -> Verdict | None:
    """No assistance while nothing is within sensor range: command equals demand."""
    if not scenario.expect.transparency:
        return None
    scans = series.get(keys.SONAR_SCAN, ())
    scan_t = [s["t"] for s in scans]
    demands = valid_demands(series)
    times = [f["t"] for f in demands]
    checked, bad = 0, []
    for cmd in _frames(series, "MOTOR_COMMAND"):
        s = cmd["signals"]
        if cmd["t"] < STARTUP_GRACE_S or s["safe_stop"]:
            continue
        i = bisect.bisect_right(scan_t, cmd["t"]) - 1
        # The DUT may still hold the scan before the latest: both must be clear.
        if i < 1 or any(d is not None for j in (i - 1, i) for d in scans[j]["d"]):
            continue
        cands = _demand_before(demands, times, cmd["t"])
        checked += 1
        if s["longitudinal_assist"] or s["lateral_assist"] or not any(
            abs(d["signals"]["v_d"] - s["v_cmd"]) <= VELOCITY_TOL
            and abs(d["signals"]["w_d"] - s["w_cmd"]) <= VELOCITY_TOL
            for d in cands
        ):
            bad.append(cmd)
    if bad:
        b = bad[0]
        return Verdict("transparency", False,
                       f"{len(bad)} of {checked} commands altered with nothing in range; first "
                       f"at t={b['t']:.3f} s", {"violations": len(bad), "checked": checked})
    if checked == 0:
        return None  # something was always in range: nothing to judge, so no verdict
    return Verdict("transparency", True,
                   f"{checked} commands with nothing in range passed through unchanged",
                   {"checked": checked})


def dut_alive(series: Series, scenario: Scenario) -> Verdict:
    """The DUT kept running and kept sending MOTOR_COMMAND and CONTROLLER_STATUS."""
    exits = [e for e in series.get(keys.DUT_EVENT, ()) if e.get("event") == "exited"]
    if exits:
        e = exits[0]
        return Verdict("DUT_EXITED", False,
                       f"DUT_EXITED at t={e['t']:.2f} s with {e['description']}",
                       {"t": e["t"], "returncode": e["returncode"]})
    problems = []
    for name, max_gap in (("MOTOR_COMMAND", LINK_LOSS_S), ("CONTROLLER_STATUS", STATUS_SILENCE_S)):
        ts = [f["t"] for f in _frames(series, name) if f["t"] >= STARTUP_GRACE_S]
        if not ts:
            problems.append(f"no {name} after t={STARTUP_GRACE_S} s")
            continue
        gap = max((b - a for a, b in itertools.pairwise(ts)), default=0.0)
        if gap > max_gap:
            problems.append(f"{name} silent for {gap * 1e3:.0f} ms (allowed {max_gap * 1e3:.0f})")
    if problems:
        return Verdict("dut_alive", False, "; ".join(problems))
    return Verdict("dut_alive", True, "DUT running and sending")


def no_spurious_safe_stop(series: Series, scenario: Scenario) -> Verdict | None:
    """Without faults, the DUT should not safe-stop once its inputs are flowing."""
    if scenario.faults:
        return None
    stops = [f for f in _frames(series, "MOTOR_COMMAND")
             if f["t"] >= STARTUP_GRACE_S and f["signals"]["safe_stop"]]
    if stops:
        return Verdict("no_spurious_safe_stop", False,
                       f"{len(stops)} safe-stop commands with healthy inputs, first at "
                       f"t={stops[0]['t']:.2f} s")
    return Verdict("no_spurious_safe_stop", True, "no safe stop with healthy inputs")


def goal(series: Series, scenario: Scenario) -> Verdict | None:
    g = scenario.expect.goal
    if g is None:
        return None
    for s in series.get(keys.PLANT_STATE, ()):
        if math.hypot(s["x"] - g.x, s["y"] - g.y) <= g.radius:
            ok = s["t"] <= g.within
            return Verdict("goal", ok, f"goal reached at t={s['t']:.1f} s (limit {g.within} s)",
                           {"t": s["t"]})
    return Verdict("goal", False, f"goal ({g.x}, {g.y}) not reached within {g.within} s")


ORACLES = (collision, min_clearance, stop_clearance, intention_preserved, transparency,
           dut_alive, no_spurious_safe_stop, goal)


def judge(series: Series, scenario: Scenario) -> list[Verdict]:
    """Every applicable verdict of one run."""
    out = []
    for oracle in ORACLES:
        v = oracle(series, scenario)
        if v is not None:
            out.append(v)
    return out


def commands_altered(series: Series) -> int:
    """MOTOR_COMMAND frames that differ from every demand they may answer: the assistance
    (and safe stops) the driver felt, counted the way the transparency oracle compares."""
    demands = valid_demands(series)
    times = [f["t"] for f in demands]
    altered = 0
    for cmd in _frames(series, "MOTOR_COMMAND"):
        s = cmd["signals"]
        cands = _demand_before(demands, times, cmd["t"])
        if cands and not any(abs(d["signals"]["v_d"] - s["v_cmd"]) <= VELOCITY_TOL
                             and abs(d["signals"]["w_d"] - s["w_cmd"]) <= VELOCITY_TOL
                             for d in cands):
            altered += 1
    return altered


def metrics(series: Series) -> dict[str, Any]:
    """Figures of a run that are not pass/fail: path length, assist time, etc."""
    states = series.get(keys.PLANT_STATE, ())
    path = sum(math.hypot(b["x"] - a["x"], b["y"] - a["y"])
               for a, b in itertools.pairwise(states))
    cmds = _frames(series, "MOTOR_COMMAND")
    dt = [b["t"] - a["t"] for a, b in itertools.pairwise(cmds)]
    long_t = sum(d for c, d in zip(cmds, dt, strict=False) if c["signals"]["longitudinal_assist"])
    lat_t = sum(d for c, d in zip(cmds, dt, strict=False) if c["signals"]["lateral_assist"])
    contacts = series.get(keys.WORLD_CONTACT, ())
    return {
        "path_length_m": round(path, 3),
        "final_pose": ({k: states[-1][k] for k in ("x", "y", "heading", "v", "w")}
                       if states else None),
        "min_clearance_m": min((c["clearance"] for c in contacts), default=None),
        "longitudinal_assist_s": round(long_t, 3),
        "lateral_assist_s": round(lat_t, 3),
        "motor_commands": len(cmds),
        "commands_altered": commands_altered(series),
    }
