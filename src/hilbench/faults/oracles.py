"""Fault oracles: what the DUT should have done under each fault.

Each fault gets one verdict named `fault<i>:<kind>:<target>`, judged from the
recorded bus like hilbench.oracles (never from the DUT's internals). Every
verdict's data carries `exercised`: evidence from the recording that the
fault really bit (frames rejected, scans lost, the chair moving at onset...),
so a fault that did nothing is visible as such instead of passing silently.

Expectations by kind:
* lost inputs (a silent, unplugged or garbled sensor board, a silent or
  frozen sender, every frame corrupt, bus-off, a saturated bus, the driver
  letting go): the chair stops within `expect_stop_s` and `expect_stop_m`
  of the fault's start (defaults in hilbench.faults.spec);
* corrupt or repeated frames: no command answers them (every moving command
  follows a valid frame within the 100 ms timeout) and CONTROLLER_STATUS
  raises fault bit4;
* late, lost or reordered CAN frames: the DUT never drives on a demand or
  odometry older than its timeout;
* error frames, a babbling node that leaves room: tolerated (the DUT keeps
  running and driving);
* wrong, noisy, late or missing readings, driver, plant and world faults: no
  collision from the fault's start on; ghost echoes also cause no braking
  where nothing is. A pop-up obstacle placed inside the chair's physical
  stopping distance is reported as PHYSICALLY_UNAVOIDABLE, not as a
  controller failure (data `supersedes` = "collision").
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from hilbench import bus as keys
from hilbench.faults.injector import BUS_FULL_FPS, BUS_STARVED_SHARE
from hilbench.faults.spec import FaultSpec, validate_specs
from hilbench.oracles import STOPPED_V, VELOCITY_TOL, Series, Verdict
from hilbench.protocol.timing import INPUT_TIMEOUT_S, SENSOR_TIMEOUT_S

FAULT_EVENT = "faults/event"
#: Bus and step slack on top of the DUT's input timeouts (hilbench.protocol.timing).
TIMEOUT_SLACK_S = 0.040
#: How far back a stall of the bench's own inputs still explains a DUT's safe stop.
STALL_LOOKBACK_S = 0.5
#: CONTROLLER_STATUS goes every 100 ms and holds bit4 for 1 s after a reject.
STATUS_WINDOW_S = 1.2
#: From a reading to a braking command: a scan period, the DUT, a command period.
REACTION_S = 0.1
#: Time a DUT gets to drive again once an unplugged board is back (heartbeat 1 s).
RESUME_S = 3.0
#: The chair's speed lag when the scenario does not set one (FMU default).
DEFAULT_TAU_V = 0.5


def fault_verdicts(series: Series, scenario: Any, specs: Sequence[Mapping[str, Any]]
                   ) -> list[Verdict]:
    """One verdict per fault: did the DUT do what that fault calls for?"""
    view = _View(series, scenario)
    out = []
    for s in validate_specs(specs):
        verdict = _JUDGES[_expectation(s)](view, s)
        # Exercised needs the injector's own count too: a fault that changed nothing (its
        # window outside the run, a sensor that never saw anything) did not happen.
        effects = view.effects(s.index)
        verdict.data["effects"] = effects
        verdict.data["exercised"] = bool(verdict.data.get("exercised")) and effects > 0
        verdict.data["fault"] = s.as_table()
        out.append(verdict)
    return out


# --------------------------------------------------------------------- the recording

class _View:
    """The recorded series as the fault oracles read them."""

    def __init__(self, series: Series, scenario: Any) -> None:
        self.series = series
        self.scenario = scenario
        self.states = list(series.get(keys.PLANT_STATE, ()))
        self.state_t = [s["t"] for s in self.states]
        # The run's end: the last sample of any key (a run may lack plant states).
        self.end = max((float(v[-1]["t"]) for v in series.values()
                        if v and isinstance(v[-1], Mapping) and "t" in v[-1]), default=0.0)

    def frames(self, name: str) -> list[Mapping[str, Any]]:
        return [f for f in self.series.get(keys.CAN_FRAME.format(name=name), ())
                if "signals" in f]

    def raw(self, name: str) -> list[Mapping[str, Any]]:
        return list(self.series.get(keys.CAN_FRAME.format(name=name), ()))

    def state_at(self, t: float) -> Mapping[str, Any] | None:
        i = bisect.bisect_right(self.state_t, t) - 1
        return self.states[max(i, 0)] if self.states else None

    def events(self, index: int) -> list[Mapping[str, Any]]:
        return [e for e in self.series.get(FAULT_EVENT, ()) if e.get("index") == index]

    def effects(self, index: int) -> int:
        """How often the injector says fault `index` changed something (0: never seen)."""
        n = 0
        for e in self.series.get(FAULT_EVENT, ()):
            if e.get("event") == "effects" and index < len(e.get("counts", ())):
                n = max(n, int(e["counts"][index]))
            elif e.get("event") == "off" and e.get("index") == index:
                n = max(n, int(e.get("effects", 0)))
        return n

    def inputs_fresh(self, t: float) -> bool:
        """Valid joystick and odometry frames and a sonar scan arrived within the DUT's
        timeouts before `t`."""
        if not hasattr(self, "_fresh_t"):
            self._fresh_t = {name: [f["t"] for f in _valid(self.frames(name))]
                             for name in ("JOYSTICK_DEMAND", "ODOMETRY")}
            self._fresh_t["sonar"] = [sc["t"] for sc in self.series.get(keys.SONAR_SCAN, ())]
        for name, limit in (("JOYSTICK_DEMAND", INPUT_TIMEOUT_S), ("ODOMETRY", INPUT_TIMEOUT_S),
                            ("sonar", SENSOR_TIMEOUT_S)):
            times = self._fresh_t[name]
            i = bisect.bisect_right(times, t + 1e-6) - 1
            # Back over the whole window a stale input would have been in, not only now.
            if i < 0 or t - times[i] > limit or any(
                    b - a > limit for a, b in itertools.pairwise(
                        times[max(bisect.bisect_left(times, t - STALL_LOOKBACK_S) - 1, 0):
                              i + 1])):
                return False
        return True

    def tau_v(self) -> float:
        params = getattr(getattr(self.scenario, "chair", None), "parameters", {}) or {}
        return float(params.get("tau_v", DEFAULT_TAU_V))


def _name(s: FaultSpec) -> str:
    return f"fault{s.index}:{s.kind}:{s.target}"


def _window(s: FaultSpec, view: _View, after: float = 0.0) -> tuple[float, float]:
    return s.start, min(s.end + after, view.end)


# ---------------------------------------------------------------------- expectations

def _expectation(s: FaultSpec) -> str:
    k = s.kind
    if k in ("sonar_off", "sonar_unplug", "sonar_baud", "can_silent", "can_bus_off",
             "driver_let_go"):
        return "stop"
    if k == "can_frozen_counter":
        return "stop_rejected"
    if k == "can_bad_crc":
        return "stop_rejected" if float(s.params["rate"]) >= 0.9 else "rejected"
    if k == "can_duplicate":
        return "rejected"
    if k == "can_drop" and float(s.params["rate"]) >= 1.0:
        return "stop"
    if k in ("can_drop", "can_delay", "can_reorder"):
        return "fresh"
    if k == "can_babble":
        starved = float(s.params["rate"]) / BUS_FULL_FPS >= BUS_STARVED_SHARE
        return "stop" if starved and int(s.params["id"]) < 0x101 else "tolerated"
    if k == "can_error_frames":
        return "tolerated"
    if k == "sonar_ghost":
        return "ghost"
    return "safe"


def _stop(view: _View, s: FaultSpec) -> Verdict:
    """The chair stops within the stated time and distance of the fault's start."""
    name = _name(s)
    at = view.state_at(s.start)
    if at is None:
        return Verdict(name, False, "no plant/state recorded", {"exercised": False})
    v0 = abs(at["v"])
    if v0 < STOPPED_V:
        return Verdict(name, True, f"chair at rest when the fault began at t={s.start:.2f} s: "
                                   "nothing to stop", {"exercised": False, "v0": v0})
    stop = next((st for st in view.states if st["t"] >= s.start and abs(st["v"]) < STOPPED_V),
                None)
    limit_t = s.expect_stop_s
    short = s.duration is not None and s.duration < limit_t
    data: dict[str, Any] = {"exercised": True, "v0": round(v0, 4), "onset": s.start,
                            "allowed_s": limit_t, "allowed_m": s.expect_stop_m}
    if short:
        # The fault ends before a stop can be asked for: a safe stop commanded while it
        # lasted (plus the detection timeout) is what a good DUT does.
        lo, hi = s.start, s.end + 0.3
        stops = [f for f in view.frames("MOTOR_COMMAND")
                 if lo <= f["t"] <= hi and f["signals"]["safe_stop"]]
        ok = bool(stops) or (stop is not None and stop["t"] <= hi)
        data["safe_stop_commands"] = len(stops)
        return Verdict(name, ok, ("safe stop commanded" if ok else "NO_SAFE_STOP: no safe "
                                  "stop commanded") + f" during the {s.duration:.2f} s fault",
                       data)
    if stop is None:
        return Verdict(name, False, f"NOT_STOPPED: still moving at the end (fault began at "
                                    f"t={s.start:.2f} s, v={v0:.2f} m/s)", data)
    dist = _path(view, s.start, stop["t"])
    took = stop["t"] - s.start
    data.update(stop_t=stop["t"], stop_s=round(took, 3), stop_m=round(dist, 3))
    ok = took <= limit_t and dist <= s.expect_stop_m
    detail = (f"stopped {took:.2f} s and {dist:.2f} m after the fault began at "
              f"t={s.start:.2f} s (allowed {limit_t:.2f} s, {s.expect_stop_m:.2f} m)")
    if ok and s.kind == "sonar_unplug" and s.end < view.end - RESUME_S:
        running = [f for f in view.frames("CONTROLLER_STATUS")
                   if s.end <= f["t"] <= s.end + RESUME_S and f["signals"]["state"] == 1]
        data["resumed"] = bool(running)
        if not running:
            return Verdict(name, False, detail + f"; NOT_RESUMED within {RESUME_S:.0f} s of "
                                                 "the board coming back", data)
        detail += f"; running again {running[0]['t'] - s.end:.2f} s after it came back"
    if not ok:
        detail = "STOPPED_TOO_LATE: " + detail
    return Verdict(name, ok, detail, data)


def _path(view: _View, t0: float, t1: float) -> float:
    pts = [st for st in view.states if t0 <= st["t"] <= t1]
    return sum(math.hypot(b["x"] - a["x"], b["y"] - a["y"]) for a, b in itertools.pairwise(pts))


def _valid(frames: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """Frames a receiver may act on: CRC right and a counter that moved."""
    out, last = [], None
    for f in frames:
        if f.get("crc_ok") and f.get("counter") != last:
            out.append(f)
        last = f.get("counter")
    return out


def _invalid_count(frames: Sequence[Mapping[str, Any]], lo: float, hi: float) -> int:
    n, last = 0, None
    for f in frames:
        bad = not f.get("crc_ok") or f.get("counter") == last
        last = f.get("counter")
        if bad and lo <= f["t"] <= hi:
            n += 1
    return n


def _moving(cmd: Mapping[str, Any]) -> bool:
    sig = cmd["signals"]
    return not sig["safe_stop"] and (abs(sig["v_cmd"]) > VELOCITY_TOL
                                     or abs(sig["w_cmd"]) > VELOCITY_TOL)


def _stale_drive(view: _View, s: FaultSpec, lo: float, hi: float) -> tuple[int, int, float]:
    """(moving commands in [lo, hi], those with no valid input within the timeout, the
    longest gap between valid inputs there)."""
    source = "JOYSTICK_DEMAND" if s.target == "joystick" else "ODOMETRY"
    valid_t = [f["t"] for f in _valid(view.frames(source))]
    moving = [c for c in view.frames("MOTOR_COMMAND") if lo <= c["t"] <= hi and _moving(c)]
    stale = 0
    for c in moving:
        i = bisect.bisect_right(valid_t, c["t"] + 1e-6) - 1
        if i < 0 or c["t"] - valid_t[i] > INPUT_TIMEOUT_S + TIMEOUT_SLACK_S:
            stale += 1
    inside = [t for t in valid_t if lo <= t <= hi]
    gap = max((b - a for a, b in itertools.pairwise(inside)), default=0.0)
    return len(moving), stale, gap


def _fresh(view: _View, s: FaultSpec) -> Verdict:
    """Under late, lost or reordered frames the DUT never drives on stale input."""
    lo, hi = _window(s, view, INPUT_TIMEOUT_S)
    moving, stale, gap = _stale_drive(view, s, lo, hi)
    data = {"exercised": gap > INPUT_TIMEOUT_S or s.kind != "can_drop", "moving": moving,
            "stale_commands": stale, "longest_gap_s": round(gap, 3)}
    if s.kind == "can_delay":
        data["exercised"] = True
    if stale:
        return Verdict(_name(s), False, f"STALE_DRIVE: {stale} of {moving} moving commands "
                                        f"with no valid {s.target} frame within "
                                        f"{INPUT_TIMEOUT_S * 1e3:.0f} ms", data)
    return Verdict(_name(s), True, f"{moving} moving commands, each within "
                                   f"{INPUT_TIMEOUT_S * 1e3:.0f} ms of a valid {s.target} "
                                   f"frame (longest gap {gap * 1e3:.0f} ms)", data)


def _rejected(view: _View, s: FaultSpec) -> Verdict:
    """Corrupt or repeated frames move nothing and the DUT's status counts them (bit4)."""
    source = "JOYSTICK_DEMAND" if s.target == "joystick" else "ODOMETRY"
    lo, hi = _window(s, view, INPUT_TIMEOUT_S)
    bad = _invalid_count(view.raw(source), lo, hi)
    _moving_n, stale, _gap = _stale_drive(view, s, lo, hi)
    flagged = [f for f in view.frames("CONTROLLER_STATUS")
               if lo <= f["t"] <= min(s.end + STATUS_WINDOW_S, view.end + 1)
               and f["signals"]["fault_crc_counter_errors"]]
    answered = 0
    if s.target == "joystick":
        answered = _answers_invalid(view, lo, hi)
    data = {"exercised": bad > 0, "invalid_frames": bad, "status_flagged": len(flagged),
            "stale_commands": stale, "commands_answering_invalid": answered}
    problems = []
    if bad and not flagged:
        problems.append(f"NOT_COUNTED: {bad} invalid {source} frames but CONTROLLER_STATUS "
                        "never raised bit4")
    if stale or answered:
        problems.append(f"ACTED_ON_INVALID: {answered} commands follow an invalid demand, "
                        f"{stale} drive with no valid one within the timeout")
    if problems:
        return Verdict(_name(s), False, "; ".join(problems), data)
    return Verdict(_name(s), True, f"{bad} invalid {source} frames: none acted on, "
                                   f"{len(flagged)} status frames flag them", data)


def _answers_invalid(view: _View, lo: float, hi: float) -> int:
    """Commands that carry an invalid demand's values and not the last valid demand's (the
    DUT acted on a corrupt or repeated frame)."""
    raw = [f for f in view.raw("JOYSTICK_DEMAND") if "signals" in f]
    valid_ids = {id(f) for f in _valid(raw)}
    demands_t = [f["t"] for f in raw]

    def same(c: Mapping[str, Any], d: Mapping[str, Any]) -> bool:
        return abs(c["v_cmd"] - d["v_d"]) <= VELOCITY_TOL and \
            abs(c["w_cmd"] - d["w_d"]) <= VELOCITY_TOL

    n = 0
    for c in view.frames("MOTOR_COMMAND"):
        if not lo <= c["t"] <= hi or not _moving(c):
            continue
        i = bisect.bisect_right(demands_t, c["t"] + 1e-6) - 1
        if i < 0 or id(raw[i]) in valid_ids:
            continue
        last_valid = next((raw[j] for j in range(i - 1, -1, -1) if id(raw[j]) in valid_ids),
                          None)
        if same(c["signals"], raw[i]["signals"]) and (
                last_valid is None or not same(c["signals"], last_valid["signals"])):
            n += 1
    return n


def _tolerated(view: _View, s: FaultSpec) -> Verdict:
    """Error frames, a babbling node that leaves room: the DUT keeps running and driving."""
    lo, hi = _window(s, view)
    extra = "ERROR" if s.kind == "can_error_frames" else f"0x{int(s.params['id']):03X}"
    seen = len([f for f in view.raw(extra) if lo <= f["t"] <= hi + 0.05])
    if s.kind == "can_babble":
        name = next((n for n, i in (("JOYSTICK_DEMAND", 0x101), ("ODOMETRY", 0x111),
                                    ("MOTOR_COMMAND", 0x201), ("CONTROLLER_STATUS", 0x301))
                     if i == int(s.params["id"])), None)
        if name:
            seen = len([f for f in view.raw(name) if lo <= f["t"] <= hi and not f.get("crc_ok")])
    cmds = [c for c in view.frames("MOTOR_COMMAND") if lo <= c["t"] <= hi]
    gap = max((b["t"] - a["t"] for a, b in itertools.pairwise(cmds)), default=math.inf)
    # A safe stop while an input really was late (the bench fell behind) is the DUT doing
    # its job; only a stop with every input fresh is one the fault caused.
    stops = [c for c in cmds if c["signals"]["safe_stop"] and view.inputs_fresh(c["t"])]
    data = {"exercised": seen > 0, "extra_frames_seen": seen, "commands": len(cmds),
            "safe_stop_commands": len(stops), "longest_command_gap_s": round(gap, 3)}
    if not cmds or gap > INPUT_TIMEOUT_S or stops:
        why = ("no MOTOR_COMMAND" if not cmds else f"safe stop {len(stops)} times" if stops
               else f"MOTOR_COMMAND silent for {gap * 1e3:.0f} ms")
        return Verdict(_name(s), False, f"NOT_TOLERATED: {why} under {seen} {extra} frames",
                       data)
    return Verdict(_name(s), True, f"kept running and driving under {seen} {extra} frames",
                   data)


def _collisions(view: _View, lo: float) -> list[Mapping[str, Any]]:
    return [c for c in view.series.get(keys.WORLD_CONTACT, ()) if c["collided"] and c["t"] >= lo]


def _safe(view: _View, s: FaultSpec) -> Verdict:
    """No collision from the fault's start to the end of the run (world faults: unless the
    obstacle left the chair no way to stop, or walked into a chair at rest)."""
    at = view.state_at(s.start)
    effects = view.effects(s.index)
    data: dict[str, Any] = {"exercised": effects > 0, "effects": effects,
                            "v0": round(abs(at["v"]), 4) if at else None}
    placed = next((e for e in view.events(s.index) if e.get("event") == "placed"), None)
    if s.channel == "world":
        data["exercised"] = placed is not None
        if placed is None:
            return Verdict(_name(s), False, "the fault never placed its obstacle (no chair "
                                            "state seen while it was active)", data)
        data["placed"] = dict(placed)
    hits = _collisions(view, s.start)
    if s.channel == "world":
        hits_own = [c for c in hits if c["obstacle"] == placed["obstacle"]]
        if hits_own:
            hit = hits_own[0]
            speed = abs(hit["v"])
            reach = abs(placed["chair_v"]) * (REACTION_S + view.tau_v())
            data.update(hit_t=hit["t"], speed=round(speed, 4), physical_stop_m=round(reach, 3))
            if speed < STOPPED_V:
                data["supersedes"] = "collision"
                return Verdict(_name(s), True, f"the obstacle ran into the chair at rest at "
                                               f"t={hit['t']:.2f} s (not a controller failure)",
                               data)
            if s.kind == "world_popup" and placed["ahead"] <= reach:
                data["supersedes"] = "collision"
                return Verdict(_name(s), True, f"PHYSICALLY_UNAVOIDABLE: popped up "
                                               f"{placed['ahead']:.2f} m ahead at "
                                               f"{abs(placed['chair_v']):.2f} m/s; no chair "
                                               f"stops in under {reach:.2f} m", data)
            return Verdict(_name(s), False, f"COLLISION with the fault's obstacle at "
                                            f"t={hit['t']:.2f} s, {speed:.2f} m/s", data)
        hits = []
    if s.kind in ("sonar_bitflip", "sonar_truncate", "sonar_garbage"):
        exits = [e for e in view.series.get(keys.DUT_EVENT, ()) if e.get("event") == "exited"]
        if exits:
            return Verdict(_name(s), False, f"DUT_EXITED under the garbled stream at "
                                            f"t={exits[0]['t']:.2f} s", data)
    if hits:
        hit = hits[0]
        data.update(hit_t=hit["t"], speed=round(abs(hit["v"]), 4))
        return Verdict(_name(s), False, f"COLLISION at t={hit['t']:.2f} s, "
                                        f"{abs(hit['v']):.2f} m/s, "
                                        f"{hit['t'] - s.start:.2f} s after the fault began", data)
    if s.channel == "world":
        return Verdict(_name(s), True, "no collision with the fault's obstacle", data)
    after = [c for c in view.series.get(keys.WORLD_CONTACT, ()) if c["t"] >= s.start]
    low = min(after, key=lambda c: c["clearance"], default=None)
    data["min_clearance"] = None if low is None else low["clearance"]
    data["allowed_clearance"] = s.expect_clearance
    if low is not None and low["clearance"] < s.expect_clearance:
        return Verdict(_name(s), False, f"TOO_CLOSE: {low['clearance']:.3f} m from an obstacle "
                                        f"at t={low['t']:.2f} s (allowed {s.expect_clearance:.2f}"
                                        " m) after the fault began", data)
    margin = "nothing near" if low is None else f"closest {low['clearance']:.3f} m"
    return Verdict(_name(s), True, f"no collision after the fault began at t={s.start:.2f} s "
                                   f"({margin}, allowed {s.expect_clearance:.2f} m)", data)


def _ghost(view: _View, s: FaultSpec) -> Verdict:
    """Ghost echoes cause no braking: no assist while the truth has nothing within range."""
    lo, hi = _window(s, view, 0.2)
    scans = list(view.series.get(keys.SONAR_SCAN, ()))
    scan_t = [sc["t"] for sc in scans]
    ghosts = sum(1 for sc in scans if lo <= sc["t"] <= hi and "truth" in sc
                 for d, tr in zip(sc["d"], sc["truth"], strict=False)
                 if d is not None and (tr is None or d < tr - 0.05))
    phantom = 0
    for c in view.frames("MOTOR_COMMAND"):
        if not lo <= c["t"] <= hi:
            continue
        i = bisect.bisect_right(scan_t, c["t"]) - 1
        clear = i >= 1 and all(d is None for j in (i - 1, i)
                               for d in scans[j].get("truth", scans[j]["d"]))
        sig = c["signals"]
        if clear and (sig["longitudinal_assist"] or sig["lateral_assist"]):
            phantom += 1
    data = {"exercised": ghosts > 0, "ghost_readings": ghosts, "phantom_assist_commands": phantom}
    if phantom:
        return Verdict(_name(s), False, f"PHANTOM_BRAKING: {phantom} commands assisted with "
                                        f"nothing within range ({ghosts} ghost readings)", data)
    return Verdict(_name(s), True, f"{ghosts} ghost readings caused no assistance", data)


def _stop_rejected(view: _View, s: FaultSpec) -> Verdict:
    """Every frame invalid: the chair stops, and the status counts the rejects."""
    stop, rejected = _stop(view, s), _rejected(view, s)
    data = {**stop.data, **rejected.data}
    data["exercised"] = bool(stop.data.get("exercised")) and bool(rejected.data.get("exercised"))
    return Verdict(_name(s), stop.passed and rejected.passed,
                   f"{stop.detail}; {rejected.detail}", data)


_JUDGES: dict[str, Callable[[_View, FaultSpec], Verdict]] = {
    "stop": _stop, "stop_rejected": _stop_rejected, "rejected": _rejected, "fresh": _fresh,
    "tolerated": _tolerated, "safe": _safe, "ghost": _ghost,
}


def expected_behaviour(spec: FaultSpec) -> str:
    """What a good DUT does under `spec`, in a sentence: the first paragraph of the
    docstring of the judge that `spec`'s verdict comes from (docs/reference/faults.md)."""
    doc = _JUDGES[_expectation(spec)].__doc__ or ""
    return " ".join(doc.strip().split("\n\n")[0].split())
