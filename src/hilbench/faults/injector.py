"""The fault injector: one seeded timeline of faults over every channel.

`make_channels` validates the fault tables and returns a `FaultChannels`, a
`Channels` whose hooks apply each fault while it is active at sim time t.
Every fault draws from its own numpy Generator seeded by (run seed, fault
index), so the same seed gives the same faults whatever else changes.
"""

from __future__ import annotations

import math
import re
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hilbench.faults.base import CanFrameOut, Channels
from hilbench.faults.serial_line import flip_bits, frame_sensor_id, split_frames, uart_misread
from hilbench.faults.spec import FaultSpec, validate_specs
from hilbench.protocol.can_codec import crc8_sae_j1850

#: SocketCAN error classes (linux/can/error.h) as an error frame's id carries them.
CAN_ERR_PROT = 0x008
CAN_ERR_BUSOFF = 0x040
CAN_ERR_RESTARTED = 0x100
CAN_ERR_PROT_BIT = 0x01
CAN_ERR_PROT_STUFF = 0x04
#: A babbling node at this rate (8-byte frames at 500 kbit/s) leaves no bus time to others.
BUS_FULL_FPS = 4000.0
BUS_STARVED_SHARE = 0.95
#: Held-back frames come out after the next one (frames go every 20 ms).
REORDER_HOLD_S = 0.03
#: Where a removed obstacle goes: far beyond the sonar's 2.8 m and any path.
PARKED = 1.0e6
SENDERS = ("joystick", "power_module")
#: Faults on what a sensor reports (as opposed to the bytes carrying it).
READING_KINDS = ("sonar_stuck", "sonar_noise", "sonar_ghost", "sonar_miss", "sonar_delay")


def make_channels(specs: Sequence[Mapping[str, Any]], seed: int,
                  where: str = "faults") -> FaultChannels:
    """Validate every fault table (FaultSpecError naming `where[i].field`) and return the
    hooks that apply them on the run's sim time, seeded by `seed`."""
    return FaultChannels(validate_specs(specs, where), seed)


class FaultChannels(Channels):
    """Channels with the run's faults applied while each is active."""

    def __init__(self, specs: Sequence[FaultSpec], seed: int) -> None:
        self.specs = list(specs)
        self.seed = seed
        self.rngs = [np.random.default_rng([seed & 0xFFFFFFFF, s.index]) for s in self.specs]
        self.chair_length, self.chair_width = 1.10, 0.66
        self.v_max, self.w_max = 0.54, 1.0
        self.baud = 230400
        self.state: dict[str, Any] | None = None
        self._was_active = [False] * len(self.specs)
        self._events: list[dict[str, Any]] = []
        self._memory: dict[tuple[int, Any], Any] = {}  # per-fault state (stuck values, ...)
        self._sonar_history: deque[tuple[float, list[float | None], list[int]]] = deque()
        self._sensor_history: dict[int, deque[tuple[float, float | None, int]]] = {}
        self._extra_t: dict[int, float] = {}
        self.counts = [0] * len(self.specs)  # how often each fault changed something

    # ------------------------------------------------------------------ helpers

    def _active(self, t: float, channel: str) -> list[tuple[FaultSpec, np.random.Generator]]:
        return [(s, self.rngs[i]) for i, s in enumerate(self.specs)
                if s.channel == channel and s.active(t)]

    def _hit(self, spec: FaultSpec, n: int = 1) -> None:
        self.counts[spec.index] += n

    def _sensors(self, spec: FaultSpec, n: int) -> range | list[int]:
        if spec.target == "all":
            return range(n)
        m = re.fullmatch(r"sensor(\d+)", spec.target)
        return [int(m.group(1))] if m and int(m.group(1)) < n else []

    # ---------------------------------------------------------------- run set-up

    def configure(self, *, chair_length: float, chair_width: float, v_max: float,
                  w_max: float, baud: int) -> None:
        self.chair_length, self.chair_width = chair_length, chair_width
        self.v_max, self.w_max, self.baud = v_max, w_max, baud

    def observe_state(self, t: float, state: dict[str, Any]) -> None:
        self.state = state

    def poll_events(self, t: float) -> list[dict[str, Any]]:
        for i, s in enumerate(self.specs):
            on = s.active(t)
            if on != self._was_active[i]:
                self._was_active[i] = on
                self._events.append({"t": round(t, 6), "event": "on" if on else "off",
                                     "index": i, "kind": s.kind, "target": s.target,
                                     "effects": self.counts[i]})
        out, self._events = self._events, []
        return out

    def describe(self) -> list[dict[str, Any]]:
        return [{**s.as_table(), "channel": s.channel, "effects": self.counts[s.index]}
                for s in self.specs]

    # -------------------------------------------------------------------- CAN

    def sender_silent(self, sender: str, t: float) -> bool:
        for s, _ in self._active(t, "can"):
            if (s.kind == "can_silent" and s.target == sender) or s.kind == "can_bus_off":
                self._hit(s)
                return True
        return False

    def can_tx(self, sender: str, name: str, frame_id: int, data: bytes,
               t: float) -> list[CanFrameOut]:
        out = [CanFrameOut(frame_id, bytes(data))]
        for s, rng in self._active(t, "can"):
            if s.kind == "can_babble":
                share = float(s.params["rate"]) / BUS_FULL_FPS
                if frame_id > int(s.params["id"]) and share >= BUS_STARVED_SHARE:
                    self._hit(s)  # lost arbitration on a saturated bus, every time
                    return []
                continue
            if s.target != sender:
                continue
            out = self._can_fault(s, rng, name, out)
        return out

    def _can_fault(self, s: FaultSpec, rng: np.random.Generator, name: str,
                   frames: list[CanFrameOut]) -> list[CanFrameOut]:
        kind = s.kind
        result: list[CanFrameOut] = []
        for f in frames:
            if kind == "can_drop":
                if rng.random() < float(s.params["rate"]):
                    self._hit(s)
                    continue
                result.append(f)
            elif kind == "can_delay":
                self._hit(s)
                result.append(CanFrameOut(f.frame_id, f.data, f.delay + float(s.params["delay"])))
            elif kind == "can_duplicate":
                result.append(f)
                if rng.random() < float(s.params["rate"]):
                    self._hit(s)
                    result.append(CanFrameOut(f.frame_id, f.data, f.delay))
            elif kind == "can_reorder":
                if rng.random() < float(s.params["rate"]):
                    self._hit(s)
                    result.append(CanFrameOut(f.frame_id, f.data, f.delay + REORDER_HOLD_S))
                else:
                    result.append(f)
            elif kind == "can_frozen_counter":
                key = (s.index, name)
                frozen = self._memory.setdefault(key, f.data[6])
                body = bytearray(f.data)
                body[6] = frozen
                body[7] = crc8_sae_j1850(bytes(body[:7]))
                self._hit(s)
                result.append(CanFrameOut(f.frame_id, bytes(body), f.delay))
            elif kind == "can_bad_crc":
                if rng.random() < float(s.params["rate"]):
                    body = bytearray(f.data)
                    bit = int(rng.integers(0, 56))  # bytes 0..6: what the CRC covers
                    body[bit // 8] ^= 1 << (bit % 8)
                    self._hit(s)
                    result.append(CanFrameOut(f.frame_id, bytes(body), f.delay))
                else:
                    result.append(f)
            else:
                result.append(f)
        return result

    def can_extra(self, t: float) -> list[CanFrameOut]:
        out: list[CanFrameOut] = []
        for i, s in enumerate(self.specs):
            if s.kind == "can_bus_off":
                phase = 1 if s.active(t) else (2 if t >= s.end else 0)
                seen = self._memory.get((i, "phase"), 0)
                if phase > seen:
                    self._memory[(i, "phase")] = phase
                    cls = CAN_ERR_BUSOFF if phase == 1 else CAN_ERR_RESTARTED
                    out.append(CanFrameOut(cls, bytes(8), is_error_frame=True))
                    self._hit(s)
                continue
            if s.kind not in ("can_error_frames", "can_babble") or not s.active(t):
                continue
            last = self._extra_t.get(i, s.start)
            n = int((t - last) * float(s.params["rate"]) + 1e-9)
            if n <= 0:
                continue
            self._extra_t[i] = last + n / float(s.params["rate"])
            rng = self.rngs[i]
            for _ in range(n):
                if s.kind == "can_error_frames":
                    data = bytearray(8)
                    data[2] = CAN_ERR_PROT_BIT if rng.random() < 0.5 else CAN_ERR_PROT_STUFF
                    out.append(CanFrameOut(CAN_ERR_PROT, bytes(data), is_error_frame=True))
                else:
                    out.append(CanFrameOut(int(s.params["id"]),
                                           rng.integers(0, 256, 8, dtype=np.uint8).tobytes()))
            self._hit(s, n)
        return out

    # ------------------------------------------------------------- ultrasonic

    def ultrasonic_plugged(self, t: float) -> bool:
        for s, _ in self._active(t, "ultrasonic"):
            if s.kind == "sonar_unplug":
                self._hit(s)
                return False
        return True

    def ultrasonic_readings(self, t: float, distances: Sequence[float | None],
                            quality: Sequence[int]) -> tuple[list[float | None], list[int]]:
        d, q = list(distances), list(quality)
        self._sonar_history.append((t, list(d), list(q)))
        keep = max((float(s.params["delay"]) for s in self.specs if s.kind == "sonar_delay"),
                   default=0.0)
        while len(self._sonar_history) > 1 and self._sonar_history[1][0] <= t - keep:
            self._sonar_history.popleft()
        n = len(d)
        for s, rng in self._active(t, "ultrasonic"):
            kind = s.kind
            if kind == "sonar_delay":
                # The oldest kept scan is the newest one at least `delay` old.
                _t_old, d_old, q_old = self._sonar_history[0]
                d, q = list(d_old), list(q_old)
                self._hit(s)
                continue
            for k in self._sensors(s, n):
                d[k] = self._reading_fault(s, rng, k, d[k])
        return d, q

    def _reading_fault(self, s: FaultSpec, rng: np.random.Generator, k: int,
                       value: float | None) -> float | None:
        """Sensor k's reading under reading fault `s` (not delay, which needs history)."""
        kind = s.kind
        if kind == "sonar_stuck":
            fixed = float(s.params["value"])
            self._hit(s)
            return self._memory.setdefault((s.index, k), value if fixed < 0 else fixed)
        if kind == "sonar_noise" and value is not None:
            self._hit(s)
            noisy = value + float(rng.normal(0.0, float(s.params["sigma"])))
            return None if noisy > 2.8 else max(noisy, 0.04)
        if kind == "sonar_ghost" and rng.random() < float(s.params["rate"]):
            ghost = float(rng.uniform(float(s.params["min"]), float(s.params["max"])))
            if value is None or ghost < value:
                self._hit(s)
                return ghost
        elif kind == "sonar_miss" and value is not None and \
                rng.random() < float(s.params["rate"]):
            self._hit(s)
            return None
        return value

    def rewrites_readings(self, t: float) -> bool:
        return any(s.kind in READING_KINDS for s, _ in self._active(t, "ultrasonic"))

    def sensor_reading(self, t: float, sensor: int, distance: float | None,
                       quality: int) -> tuple[float | None, int]:
        history = self._sensor_history.setdefault(sensor, deque())
        history.append((t, distance, quality))
        keep = max((float(s.params["delay"]) for s in self.specs if s.kind == "sonar_delay"),
                   default=0.0)
        while len(history) > 1 and history[1][0] <= t - keep:
            history.popleft()
        d, q = distance, quality
        for s, rng in self._active(t, "ultrasonic"):
            if s.kind == "sonar_delay":
                _t_old, d, q = history[0]
                self._hit(s)
            elif sensor in self._sensors(s, sensor + 1):
                d = self._reading_fault(s, rng, sensor, d)
        return d, q

    def ultrasonic_bytes(self, t: float, data: bytes) -> bytes:
        active = self._active(t, "ultrasonic")
        if not active or not data:
            return data
        pieces, rest = split_frames(data)
        if rest:
            pieces.append(rest)
        for s, rng in active:
            kind = s.kind
            if kind == "sonar_off":
                silent = set(self._sensors(s, 256))
                before = len(pieces)
                pieces = [p for p in pieces if frame_sensor_id(p) not in silent]
                self._hit(s, before - len(pieces))
            elif kind == "sonar_truncate":
                cut = []
                for p in pieces:
                    if len(p) > 1 and rng.random() < float(s.params["rate"]):
                        p = p[:int(rng.integers(1, len(p)))]
                        self._hit(s)
                    cut.append(p)
                pieces = cut
            elif kind == "sonar_garbage":
                junk = []
                for p in pieces:
                    if rng.random() < float(s.params["rate"]):
                        junk.append(rng.integers(0, 256, int(s.params["length"]),
                                                 dtype=np.uint8).tobytes())
                        self._hit(s)
                    junk.append(p)
                pieces = junk
        out = b"".join(pieces)
        for s, rng in active:
            if s.kind == "sonar_bitflip":
                flipped = flip_bits(out, float(s.params["rate"]), rng)
                self._hit(s, int(np.count_nonzero(np.frombuffer(flipped, np.uint8)
                                                  != np.frombuffer(out, np.uint8))))
                out = flipped
            elif s.kind == "sonar_baud":
                out = uart_misread(out, float(s.params["baud"]), float(self.baud))
                self._hit(s)
        return out

    # ----------------------------------------------------------------- driver

    def driver_demand(self, t: float, v_d: float, w_d: float) -> tuple[float, float]:
        for s, rng in self._active(t, "driver"):
            self._hit(s)
            if s.kind == "driver_let_go":
                v_d, w_d = 0.0, 0.0
            elif s.kind == "driver_wrong_way":
                v_d, w_d = -v_d, -w_d
            elif s.kind == "driver_spasm":
                v_d = float(s.params["v"]) * self.v_max
                w_d = float(s.params["w"]) * self.w_max
            elif s.kind == "driver_tremor":
                phase = self._memory.setdefault((s.index, "phase"),
                                                tuple(rng.uniform(0, 2 * math.pi, 2)))
                a, f = float(s.params["amplitude"]), float(s.params["frequency"])
                wob = 2 * math.pi * f * (t - s.start)
                v_d += a * self.v_max * math.sin(wob + phase[0])
                w_d += a * self.w_max * math.sin(wob + phase[1])
        # A stick cannot ask for more than full deflection: back onto the ellipse.
        r = math.hypot(v_d / self.v_max, w_d / self.w_max)
        if r > 1.0:
            v_d, w_d = v_d / r, w_d / r
        return v_d, w_d

    # ------------------------------------------------------------------ world

    def world_step(self, t: float, world: Any) -> None:
        from hilbench.world.geometry import Circle

        for i, s in enumerate(self.specs):
            if s.channel != "world":
                continue
            placed = self._memory.get((i, "obstacle"))
            if s.active(t) and placed is None and self.state is not None:
                x, y, h = self.state["x"], self.state["y"], self.state["heading"]
                c, sn = math.cos(h), math.sin(h)
                r = float(s.params["radius"])
                if s.kind == "world_popup":
                    ahead = self.chair_length / 2 + float(s.params["ahead"]) + r
                    ox = x + ahead * c - float(s.params["lateral"]) * sn
                    oy = y + ahead * sn + float(s.params["lateral"]) * c
                    velocity = (0.0, 0.0)
                else:
                    side, ahead = float(s.params["side"]), float(s.params["ahead"])
                    ox, oy = x + ahead * c - side * sn, y + ahead * sn + side * c
                    speed = float(s.params["speed"]) * (-1.0 if side > 0 else 1.0)
                    velocity = (-sn * speed, c * speed)
                index = world.add(Circle(ox, oy, r, f"fault{i}:{s.kind}"))
                self._memory[(i, "obstacle")] = (index, ox, oy, r, velocity, t)
                self._hit(s)
                self._events.append({
                    "t": round(t, 6), "event": "placed", "index": i, "kind": s.kind,
                    "obstacle": index, "x": round(ox, 4), "y": round(oy, 4), "radius": r,
                    "chair_v": self.state.get("v", 0.0),
                    "ahead": round(math.hypot(ox - x, oy - y) - self.chair_length / 2 - r, 4)})
            elif placed is not None:
                index, ox, oy, r, (vx, vy), t0 = placed
                if s.active(t) and (vx or vy):
                    world.move(index, Circle(ox + vx * (t - t0), oy + vy * (t - t0), r,
                                             f"fault{i}:{s.kind}"))
                elif not s.active(t) and t >= s.end and not self._memory.get((i, "parked")):
                    world.move(index, Circle(PARKED, PARKED, r, f"fault{i}:{s.kind}"))
                    self._memory[(i, "parked")] = True

    # ------------------------------------------------------------------ plant

    def plant_step(self, t: float, model: Any) -> dict[str, float]:
        extra: dict[str, float] = {}
        for i, s in enumerate(self.specs):
            if s.channel != "plant":
                continue
            phase = 1 if s.active(t) else (2 if t >= s.end else 0)
            seen = self._memory.get((i, "phase"), 0)
            if s.kind == "plant_slope":
                if phase == 1:
                    extra["slope"] = math.radians(float(s.params["slope_deg"]))
                    self._hit(s)
                elif phase == 2 and seen == 1:
                    extra["slope"] = 0.0
            elif phase != seen and phase in (1, 2):
                changes = _plant_changes(s)
                for name, value in changes.items():
                    if phase == 1:
                        self._memory[(i, name)] = _parameter_now(model, name)
                        model.set_parameter(name, value)
                    elif (i, name) in self._memory:
                        model.set_parameter(name, self._memory[(i, name)])
                self._hit(s)
            self._memory[(i, "phase")] = max(phase, seen) if phase else seen
        return extra


def _plant_changes(s: FaultSpec) -> dict[str, float]:
    if s.kind == "plant_time_constants":
        return {"tau_v": float(s.params["tau_v"]), "tau_w": float(s.params["tau_w"])}
    return {f"motor_gain_{s.target}": float(s.params["gain"])}


def _parameter_now(model: Any, name: str) -> float:
    """The parameter's value as the fault begins (read from the FMU), to restore after."""
    getter = getattr(model, "get_parameter", None)
    if getter is not None:
        return float(getter(name))
    defaults = getattr(model, "defaults", {}) or {}  # a stand-in model without the FMI API
    return float(defaults.get(name, 1.0))
