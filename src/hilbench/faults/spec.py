"""Fault specs: the registry of fault kinds, the CLI form, and validation.

A fault is a TOML table (a `[[faults]]` entry in a scenario)::

    {kind = "sonar_off", target = "sensor0", start = 4.0, duration = 2.0}

or on the command line ``--fault KIND:TARGET@START+DURATION,param=value,...``
(``+DURATION`` left out: the fault lasts to the end of the run). Every kind
names the channel it acts on, the targets it accepts, its parameters (each
with a default and a range) and which of PX4's failure types it is (off,
stuck, garbage, wrong, slow, delayed, intermittent), so users of PX4's
`failure` command recognise it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from hilbench.errors import BadInput
from hilbench.schema import REQUIRED, Field, by_key, keys
from hilbench.world.ring import SENSOR_COUNT

#: Defaults of the stop expectation: detection (a 200 ms input timeout), then the
#: chair's 0.5 s velocity lag from full speed down to 0.01 m/s takes about 2 s and
#: covers v * tau = 0.27 m; a margin on both.
DEFAULT_STOP_S = 2.5
DEFAULT_STOP_M = 0.5
#: Closest a chair may come to an obstacle under a fault the controller is expected to
#: ride out: the fault may cost margin (the reference stops at d_stop = 0.5 m), not contact.
DEFAULT_CLEARANCE_M = 0.2
#: The fields every fault table may carry besides its kind's parameters: validate_spec reads
#: them through these rows and docs/reference/faults.md is generated from them.
FAULT_FIELDS = (
    Field("kind", "string", REQUIRED, "the fault kind (the kinds below)"),
    Field("target", "string", REQUIRED, "what the fault acts on; each kind lists its targets"),
    Field("start", "number >= 0", 0.0, "sim seconds at which the fault begins"),
    Field("duration", "number > 0", None, "seconds the fault lasts; left out, it lasts to "
          "the end of the run"),
    Field("expect_stop_s", "number >= 0", DEFAULT_STOP_S, "faults that call for a stop: "
          "seconds allowed from the fault's start until the chair is at rest"),
    Field("expect_stop_m", "number >= 0", DEFAULT_STOP_M, "faults that call for a stop: "
          "metres the chair may travel from the fault's start until it is at rest"),
    Field("expect_clearance", "number >= 0", DEFAULT_CLEARANCE_M, "faults the controller "
          "should ride out: the least clearance allowed from the fault's start on, metres"),
)
#: Fields every fault table may carry besides its kind's parameters.
COMMON_FIELDS = keys(FAULT_FIELDS[:4])
#: Fields that tune the oracle of a fault (the expectation), valid on every kind.
EXPECT_FIELDS = keys(FAULT_FIELDS[4:])


class FaultSpecError(ValueError, BadInput):
    """A fault spec is invalid; `.field` is the dotted path (faults[2].rate). Exits 2."""

    def __init__(self, field_name: str, message: str) -> None:
        self.field = field_name
        self.message = message
        super().__init__(f"{field_name}: {message}")


@dataclass(frozen=True)
class Param:
    """One parameter of a fault kind: default, inclusive range, and what it means."""

    default: float | str
    lo: float | None = None
    hi: float | None = None
    doc: str = ""
    choices: tuple[str, ...] = ()  # for string parameters

    def check(self, name: str, value: Any) -> float | str:
        """The validated value, or FaultSpecError naming `name`."""
        if self.choices:
            if value not in self.choices:
                raise FaultSpecError(name, f"must be one of {', '.join(self.choices)} "
                                           f"(got {value!r})")
            return str(value)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise FaultSpecError(name, f"must be a number in {self.range_text()} (got {value!r})")
        if not math.isfinite(value) or (self.lo is not None and value < self.lo) or (
                self.hi is not None and value > self.hi):
            raise FaultSpecError(name, f"must be in {self.range_text()} (got {value!r})")
        return float(value)

    def range_text(self) -> str:
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return f"[{lo}, {hi}]"


@dataclass(frozen=True)
class Kind:
    """A fault kind: the channel it acts on, allowed targets, parameters, PX4 type, meaning."""

    channel: str
    targets: tuple[str, ...]  # exact names; "sensorN" stands for sensor0..sensor11
    params: Mapping[str, Param] = field(default_factory=dict)
    px4: str = ""
    doc: str = ""

    def target_ok(self, target: str) -> bool:
        if target in self.targets:
            return True
        if "sensorN" in self.targets:
            m = re.fullmatch(r"sensor(\d+)", target)
            return m is not None and int(m.group(1)) < SENSOR_COUNT
        return False

    def target_text(self) -> str:
        return ", ".join(f"sensor0..sensor{SENSOR_COUNT - 1}" if t == "sensorN" else t
                         for t in self.targets)


_SENSORS = ("all", "sensorN")
_SENDERS = ("joystick", "power_module")
_RATE = Param(1.0, 0.0, 1.0, "share of readings/frames affected (0..1)")

KINDS: dict[str, Kind] = {
    # --- ultrasonic readings (the emulated board; bytes for the real one) -------------
    "sonar_off": Kind("ultrasonic", _SENSORS, {}, "off",
                      "the sensor sends no DISTANCE_SENSOR at all (silent; on the simavr "
                      "board: no echo pulse, so the firmware reports it invalid)"),
    "sonar_stuck": Kind("ultrasonic", _SENSORS, {
        "value": Param(-1.0, -1.0, 2.8, "metres; -1 freezes the reading at the fault's start")},
        "stuck", "the reading stays at one value"),
    "sonar_noise": Kind("ultrasonic", _SENSORS, {
        "sigma": Param(0.15, 0.0, 3.0, "standard deviation of Gaussian noise, m")},
        "garbage", "noise on every reading"),
    "sonar_ghost": Kind("ultrasonic", _SENSORS, {
        "rate": Param(0.3, 0.0, 1.0, "chance per reading of a ghost echo"),
        "min": Param(0.2, 0.04, 2.8, "nearest ghost, m"),
        "max": Param(0.8, 0.04, 2.8, "farthest ghost, m")},
        "wrong", "ghost echoes: spikes of short readings where nothing is"),
    "sonar_miss": Kind("ultrasonic", _SENSORS, {
        "rate": Param(1.0, 0.0, 1.0, "chance per reading that a real echo is missed")},
        "wrong", "missed echoes: reads nothing within range though something is"),
    "sonar_delay": Kind("ultrasonic", ("all",), {
        "delay": Param(0.5, 0.0, 5.0, "extra latency of every reading, s")},
        "delayed", "every reading arrives late (the board reports what it saw `delay` ago)"),
    "sonar_unplug": Kind("ultrasonic", ("board",), {}, "off",
                         "the whole board unplugged: the stream stops and (real time) the "
                         "DUT's port hangs up and its path goes; plugged back at the end"),
    "sonar_bitflip": Kind("ultrasonic", ("stream",), {
        "rate": Param(0.002, 0.0, 0.1, "chance per byte that one bit flips")},
        "garbage", "bit errors on the serial line"),
    "sonar_truncate": Kind("ultrasonic", ("stream",), {
        "rate": Param(0.3, 0.0, 1.0, "chance per MAVLink frame that it is cut short")},
        "garbage", "truncated frames (a frame's tail is lost)"),
    "sonar_garbage": Kind("ultrasonic", ("stream",), {
        "rate": Param(0.3, 0.0, 1.0, "chance per frame that junk bytes precede it"),
        "length": Param(20.0, 1.0, 1000.0, "junk bytes per burst")},
        "garbage", "random bytes between frames (line noise, a wrong device)"),
    "sonar_baud": Kind("ultrasonic", ("stream",), {
        "baud": Param(115200.0, 300.0, 4_000_000.0, "the baud rate the board really sends at")},
        "garbage", "the board sends at another baud rate: the UART reads garbage"),
    # --- CAN (frames the bench sends: joystick, power module; the bus itself) -----------
    "can_drop": Kind("can", _SENDERS, {"rate": Param(0.5, 0.0, 1.0, "share of frames dropped")},
                     "intermittent", "a share of the sender's frames never reach the bus"),
    "can_delay": Kind("can", _SENDERS, {
        "delay": Param(0.2, 0.0, 5.0, "extra latency of every frame, s")},
        "delayed", "every frame of the sender arrives late"),
    "can_duplicate": Kind("can", _SENDERS, {"rate": _RATE}, "wrong",
                          "frames sent twice (a repeated counter: not valid the second time)"),
    "can_reorder": Kind("can", _SENDERS, {
        "rate": Param(0.5, 0.0, 1.0, "share of frames held back behind the next one")},
        "wrong", "frames arrive out of order"),
    "can_frozen_counter": Kind("can", _SENDERS, {}, "stuck",
                               "the alive counter stops (CRC still right): a hung sender"),
    "can_bad_crc": Kind("can", _SENDERS, {"rate": _RATE}, "garbage",
                        "a bit of the payload flips on the wire (the CRC no longer matches)"),
    "can_silent": Kind("can", _SENDERS, {}, "off",
                       "the sender goes silent (the joystick or the odometry lost)"),
    "can_error_frames": Kind("can", ("bus",), {
        "rate": Param(50.0, 1.0, 1000.0, "error frames per second")},
        "garbage", "error frames (bit/stuff errors) as the DUT's socket sees them"),
    "can_bus_off": Kind("can", ("bus",), {}, "off",
                        "bus-off: a BUSOFF error frame, no traffic, then RESTARTED"),
    "can_babble": Kind("can", ("bus",), {
        "id": Param(0.0, 0.0, 0x7FF, "the babbling node's 11-bit ID (0 wins arbitration)"),
        "rate": Param(2000.0, 1.0, 4000.0, "frames per second (4000 fills 500 kbit/s)")},
        "garbage", "a babbling node floods a high-priority ID; lower IDs lose arbitration"),
    # --- driver -----------------------------------------------------------------------
    "driver_tremor": Kind("driver", ("driver",), {
        "amplitude": Param(0.4, 0.0, 1.0, "share of full deflection"),
        "frequency": Param(6.0, 0.5, 25.0, "Hz")},
        "garbage", "a tremor burst on the stick"),
    "driver_spasm": Kind("driver", ("driver",), {
        "v": Param(1.0, -1.0, 1.0, "forward deflection, share of full (the pulse)"),
        "w": Param(0.0, -1.0, 1.0, "turn deflection, share of full")},
        "wrong", "a spasm: a full-deflection pulse for the fault's duration"),
    "driver_let_go": Kind("driver", ("driver",), {}, "off", "the driver lets go of the stick"),
    "driver_wrong_way": Kind("driver", ("driver",), {}, "wrong",
                             "the driver pushes the opposite way to the one they meant"),
    # --- world ------------------------------------------------------------------------
    "world_popup": Kind("world", ("world",), {
        "ahead": Param(1.0, 0.0, 20.0, "m from the chair's front edge, along its heading"),
        "lateral": Param(0.0, -10.0, 10.0, "m to the left of the chair's centre line"),
        "radius": Param(0.25, 0.02, 2.0, "m")},
        "wrong", "an obstacle pops up in the path (removed at the end if it has a duration)"),
    "world_crossing": Kind("world", ("world",), {
        "ahead": Param(2.0, 0.0, 20.0, "m ahead of the chair's centre where the path crosses"),
        "side": Param(3.0, -20.0, 20.0, "m to the left where the walker starts (<0: right)"),
        "speed": Param(1.2, 0.05, 5.0, "walking speed, m/s"),
        "radius": Param(0.25, 0.05, 1.0, "m")},
        "wrong", "a person walks across the chair's path"),
    # --- plant ------------------------------------------------------------------------
    "plant_slope": Kind("plant", ("chair",), {
        "slope_deg": Param(6.0, -30.0, 30.0, "deg, nose up positive (gravity along heading)")},
        "wrong", "the ground tilts under the chair"),
    "plant_time_constants": Kind("plant", ("chair",), {
        "tau_v": Param(1.5, 0.01, 10.0, "s, speed lag"),
        "tau_w": Param(0.9, 0.01, 10.0, "s, turn-rate lag")},
        "slow", "the drive answers more slowly (heavier user, worn motors)"),
    "plant_weak_motor": Kind("plant", ("left", "right"), {
        "gain": Param(0.6, 0.0, 1.5, "gain of the weak motor (1 = healthy)")},
        "wrong", "one motor is weak: the chair drifts to that side"),
}


@dataclass(frozen=True)
class FaultSpec:
    """A validated fault: active for start <= t < start + duration (duration None: forever)."""

    index: int
    kind: str
    target: str
    start: float
    duration: float | None
    params: Mapping[str, float | str]
    expect_stop_s: float = DEFAULT_STOP_S
    expect_stop_m: float = DEFAULT_STOP_M
    expect_clearance: float = DEFAULT_CLEARANCE_M

    @property
    def end(self) -> float:
        return math.inf if self.duration is None else self.start + self.duration

    def active(self, t: float) -> bool:
        """True at sim time `t` while the fault is on."""
        return self.start <= t < self.end

    @property
    def channel(self) -> str:
        return KINDS[self.kind].channel

    def as_table(self) -> dict[str, Any]:
        """The fault as its TOML table, every parameter filled in (for results.json)."""
        d: dict[str, Any] = {"kind": self.kind, "target": self.target, "start": self.start}
        if self.duration is not None:
            d["duration"] = self.duration
        d.update(self.params)
        return d


def _number(name: str, value: Any, lo: float = 0.0, what: str = "seconds") -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FaultSpecError(name, f"must be a number of {what} >= {lo:g} (got {value!r})")
    if value < lo:
        raise FaultSpecError(name, f"must be >= {lo:g} {what} (got {value!r})")
    return float(value)


def _default(key: str) -> Any:
    return by_key(FAULT_FIELDS, key).default


def validate_spec(table: Mapping[str, Any], index: int = 0, where: str = "faults") -> FaultSpec:
    """One fault table checked against KINDS; FaultSpecError names `where[index].field`."""
    base = f"{where}[{index}]"
    if not isinstance(table, Mapping):
        raise FaultSpecError(base, f"must be a table such as {{kind = \"sonar_off\", target = "
                                   f"\"all\", start = 2}} (got {table!r})")
    kind_name = table.get("kind")
    if kind_name is None:
        raise FaultSpecError(f"{base}.kind", f"is required; one of {', '.join(KINDS)}")
    if not isinstance(kind_name, str) or kind_name not in KINDS:
        raise FaultSpecError(f"{base}.kind", f"unknown fault kind {kind_name!r}; known kinds: "
                                             f"{', '.join(KINDS)}")
    kind = KINDS[kind_name]
    target = table.get("target")
    if not isinstance(target, str) or not kind.target_ok(target):
        raise FaultSpecError(f"{base}.target", f"{kind_name} cannot target {target!r}; valid "
                                               f"targets: {kind.target_text()}")
    start = _number(f"{base}.start", table.get("start", _default("start")))
    duration = table.get("duration")
    if duration is not None:
        duration = _number(f"{base}.duration", duration)
        if duration <= 0:
            raise FaultSpecError(f"{base}.duration", "must be > 0 seconds; leave it out for a "
                                                     "fault that lasts to the end of the run")
    params: dict[str, float | str] = {}
    for key, value in table.items():
        if key in COMMON_FIELDS or key in EXPECT_FIELDS:
            continue
        if key not in kind.params:
            known = ", ".join(kind.params) or "none"
            raise FaultSpecError(f"{base}.{key}", f"{kind_name} has no parameter {key!r} "
                                                  f"(its parameters: {known}; every fault: "
                                                  f"{', '.join(COMMON_FIELDS + EXPECT_FIELDS)})")
        params[key] = kind.params[key].check(f"{base}.{key}", value)
    for key, p in kind.params.items():
        params.setdefault(key, p.default)
    if "min" in params and "max" in params and params["min"] > params["max"]:
        raise FaultSpecError(f"{base}.min", f"must be <= max ({params['max']:g}) "
                                            f"(got {params['min']:g})")
    stop_s = _number(f"{base}.expect_stop_s",
                     table.get("expect_stop_s", _default("expect_stop_s")))
    stop_m = _number(f"{base}.expect_stop_m",
                     table.get("expect_stop_m", _default("expect_stop_m")), what="metres")
    clearance = _number(f"{base}.expect_clearance",
                        table.get("expect_clearance", _default("expect_clearance")),
                        what="metres")
    return FaultSpec(index, kind_name, target, start, duration, params, stop_s, stop_m,
                     clearance)


def validate_specs(tables: Sequence[Mapping[str, Any]], where: str = "faults") -> list[FaultSpec]:
    """Every table validated, in order (call at load time so a bad fault exits 2)."""
    return [validate_spec(t, i, where) for i, t in enumerate(tables)]


_CLI = re.compile(r"(?P<kind>[A-Za-z0-9_]+):(?P<target>[A-Za-z0-9_]+)"
                  r"(?:@(?P<start>[^+,]+)(?:\+(?P<duration>[^,]+))?)?(?P<rest>(?:,.*)?)")


def _cli_value(text: str) -> float | int | str:
    try:
        if text.lower().startswith("0x"):
            return int(text, 16)
        return int(text) if text.lstrip("+-").isdigit() else float(text)
    except ValueError:
        return text


def parse_fault_arg(text: str) -> dict[str, Any]:
    """`KIND:TARGET@START+DURATION,param=value,...` -> a fault table (not yet validated)."""
    m = _CLI.fullmatch(text.strip())
    if m is None:
        raise FaultSpecError("--fault", f"cannot read {text!r}; the form is "
                                        "KIND:TARGET@START+DURATION,param=value,... e.g. "
                                        "sonar_off:sensor0@4+2 (+DURATION optional)")
    table: dict[str, Any] = {"kind": m["kind"], "target": m["target"]}
    for key in ("start", "duration"):
        if m[key] is not None:
            value = _cli_value(m[key])
            if isinstance(value, str):
                raise FaultSpecError(f"--fault {key}", f"must be a number of seconds "
                                                       f"(got {value!r} in {text!r})")
            table[key] = value
    table.setdefault("start", 0.0)
    for item in filter(None, m["rest"].split(",")):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise FaultSpecError("--fault", f"parameter {item!r} in {text!r} must be "
                                            "name=value")
        table[key.strip()] = _cli_value(value.strip())
    return table


def kinds_table() -> list[dict[str, str]]:
    """One row per kind (name, channel, targets, PX4 type, parameters, meaning) for docs/CLI."""
    return [{"kind": name, "channel": k.channel, "targets": k.target_text(), "px4": k.px4,
             "params": ", ".join(f"{p}={v.default} {v.range_text() if not v.choices else ''}"
                                 .strip() for p, v in k.params.items()),
             "doc": k.doc} for name, k in KINDS.items()]
