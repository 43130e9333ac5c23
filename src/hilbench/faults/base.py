"""The hooks through which faults reach the bench's channels.

Every node calls its hook on every step; `Channels` passes everything
through unchanged, so a run without faults is the plain run. The fault
injector (hilbench.faults.injector) overrides the hooks for the faults that
are active at sim time `t`. Nodes never know which fault is active: they
only route their outputs through the hook.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


@dataclass
class CanFrameOut:
    """A frame a bench node wants on the bus, `delay` seconds of sim time from now."""

    frame_id: int
    data: bytes
    delay: float = 0.0
    is_error_frame: bool = False


class Channels:
    """Pass-through hooks: the run without faults."""

    def can_tx(self, sender: str, name: str, frame_id: int, data: bytes,
               t: float) -> list[CanFrameOut]:
        """What actually goes on the bus when `sender` sends DBC message `name`."""
        return [CanFrameOut(frame_id, data)]

    def can_extra(self, t: float) -> list[CanFrameOut]:
        """Frames nobody asked for (a babbling node, error frames) to inject at `t`."""
        return []

    def sender_silent(self, sender: str, t: float) -> bool:
        """True while `sender` (joystick, power_module) sends nothing at all."""
        return False

    def ultrasonic_readings(self, t: float, distances: Sequence[float | None],
                            quality: Sequence[int]) -> tuple[list[float | None], list[int]]:
        """The readings the (emulated) board reports, per sensor, after sensor faults."""
        return list(distances), list(quality)

    def rewrites_readings(self, t: float) -> bool:
        """True while a reading fault is active (the serial proxy then decodes and
        re-encodes the real board's DISTANCE_SENSOR frames through sensor_reading)."""
        return False

    def sensor_reading(self, t: float, sensor: int, distance: float | None,
                       quality: int) -> tuple[float | None, int]:
        """One sensor's reading from a real board after reading faults (serial proxy)."""
        return distance, quality

    def ultrasonic_bytes(self, t: float, data: bytes) -> bytes:
        """The bytes on the serial line after byte-level faults (flips, truncation, ...)."""
        return data

    def ultrasonic_plugged(self, t: float) -> bool:
        """False while the board is unplugged (stream stops, the port hangs up)."""
        return True

    def driver_demand(self, t: float, v_d: float, w_d: float) -> tuple[float, float]:
        """The demand after driver faults (tremor burst, spasm, letting go, wrong way)."""
        return v_d, w_d

    def world_step(self, t: float, world: Any) -> None:
        """Change the world at `t` (a pop-up obstacle, a person walking across)."""

    def plant_step(self, t: float, model: Any) -> dict[str, float]:
        """Plant parameter changes at `t`; returns extra inputs such as {'slope': rad}."""
        return {}

    def describe(self) -> list[dict[str, Any]]:
        """The faults of this run, for results.json and the report."""
        return []

    # Hooks called by the fault node (hilbench.nodes.fault_node) only.

    def configure(self, *, chair_length: float, chair_width: float, v_max: float,
                  w_max: float, baud: int) -> None:
        """What the faults need to know about the run before t = 0."""

    def observe_state(self, t: float, state: dict[str, Any]) -> None:
        """The chair's latest plant/state sample (pop-ups are placed relative to it)."""

    def poll_events(self, t: float) -> list[dict[str, Any]]:
        """Faults that switched on or off (and what they did) since the last poll."""
        return []
