"""The ultrasonic ring's MAVLink v2 profile (docs/contracts/ultrasonic-mavlink.md).

The encoder plays the Arduino: a HEARTBEAT a second and, every 50 ms, one DISTANCE_SENSOR per
sensor. The decoder reads such a stream (from the emulator or a real board) back into
bearings and distances. Both use pymavlink's generated `common` dialect for the wire format.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator.mavcrc import x25crc

from hilbench.protocol.mavlink_framing import MavlinkFramer
from hilbench.world.ring import MAX_RANGE_M, MIN_RANGE_M, SensorSpec, default_ring

#: Profile constants (docs/contracts/ultrasonic-mavlink.md).
DEFAULT_BAUD = 230400
DEFAULT_COMPONENT_ID = mavlink.MAV_COMP_ID_PERIPHERAL
SCAN_PERIOD_S = 0.050
HEARTBEAT_PERIOD_S = 1.0
BOARD_LOST_AFTER_S = 3.0
MIN_DISTANCE_CM = round(MIN_RANGE_M * 100)
MAX_DISTANCE_CM = round(MAX_RANGE_M * 100)
#: `current_distance` value meaning "nothing within range".
NOTHING_IN_RANGE_CM = MAX_DISTANCE_CM + 1
COVARIANCE_UNKNOWN = 255
QUALITY_GOOD = 100
QUALITY_INVALID = 1

# MAV_SENSOR_ROTATION_NONE .. YAW_315 are pure yaws in 45 deg steps (FRD, clockwise).
_STANDARD_YAW_ROTATIONS = 8


def wrap_angle(angle: float) -> float:
    """`angle` in radians mapped to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def bearing_to_quaternion(bearing: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a sensor facing `bearing` (rad CCW), in the FRD body frame."""
    yaw_frd = -bearing  # FRD yaw is clockwise-positive; our bearings are counter-clockwise.
    return (math.cos(yaw_frd / 2.0), 0.0, 0.0, math.sin(yaw_frd / 2.0))


def quaternion_to_bearing(q: Sequence[float]) -> float | None:
    """Bearing (rad CCW, (-pi, pi]) of a sensor from its FRD quaternion; None if q is zero."""
    w, x, y, z = (float(c) for c in q)
    if w * w + x * x + y * y + z * z < 1e-12:
        return None
    yaw_frd = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return wrap_angle(-yaw_frd)


@dataclass
class Reading:
    """One DISTANCE_SENSOR message, in bench units."""

    sensor_id: int
    bearing: float  # rad, counter-clockwise from forward, (-pi, pi]; nan if not given
    distance_m: float | None  # None: nothing within range (max_distance + 1 or more)
    valid: bool  # False: signal_quality 1, a reading outside the sensor's limits, or no bearing
    time_boot_ms: int
    fov: float  # rad, horizontal beam width
    signal_quality: int = 0
    system_id: int = 0
    component_id: int = 0


@dataclass
class Heartbeat:
    """A HEARTBEAT from the ring board."""

    system_id: int
    component_id: int
    time: float | None = None  # the receiver's clock at feed(), if the caller gave one


class _ByteSink:
    """File-like sink pymavlink writes packed frames into (one write per message)."""

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))

    def take_frames(self) -> list[bytes]:
        out = self.frames
        self.frames = []
        return out


class UltrasonicEncoder:
    """Produces the ring board's byte stream: heartbeats and scans of DISTANCE_SENSOR frames."""

    def __init__(
        self,
        ring: Sequence[SensorSpec] | None = None,
        system_id: int = 1,
        component_id: int = DEFAULT_COMPONENT_ID,
    ) -> None:
        self.ring: list[SensorSpec] = list(ring) if ring is not None else default_ring()
        if not self.ring:
            raise ValueError("ring: need at least one SensorSpec")
        if not 1 <= system_id <= 255 or not 0 <= component_id <= 255:
            raise ValueError(
                f"system_id must be 1..255 and component_id 0..255, got {system_id}, "
                f"{component_id}"
            )
        ids = [s.index for s in self.ring]
        if len(set(ids)) != len(ids) or not all(0 <= i <= 255 for i in ids):
            raise ValueError(f"ring: sensor indices must be unique and 0..255, got {ids}")
        self._sink = _ByteSink()
        self._mav = mavlink.MAVLink(self._sink, srcSystem=system_id, srcComponent=component_id)
        self._quaternions = [bearing_to_quaternion(s.bearing) for s in self.ring]
        # The per-sensor constants of a DISTANCE_SENSOR, in its wire order after the three
        # varying fields (time, distance; quality last), for packing scans without pymavlink.
        self._constants = [
            (spec.index, spec.fov, spec.fov, *q) for spec, q in zip(self.ring, self._quaternions,
                                                                     strict=True)
        ]

    def heartbeat(self) -> bytes:
        """One HEARTBEAT frame: an onboard controller, no autopilot, active."""
        self._mav.send(
            self._mav.heartbeat_encode(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink.MAV_STATE_ACTIVE,
            )
        )
        return b"".join(self._sink.take_frames())

    def scan(
        self,
        time_boot_ms: int,
        distances_m: Sequence[float | None],
        quality: Sequence[int] | None = None,
    ) -> bytes:
        """One scan: a DISTANCE_SENSOR per ring sensor, in ring order (see ``scan_frames``)."""
        return b"".join(self.scan_frames(time_boot_ms, distances_m, quality))

    def scan_frames(
        self,
        time_boot_ms: int,
        distances_m: Sequence[float | None],
        quality: Sequence[int] | None = None,
    ) -> list[bytes]:
        """One scan as its frames: a DISTANCE_SENSOR per ring sensor, in ring order.

        A distance of None, nan or beyond 2.8 m is sent as max_distance + 1 (nothing in
        range); below 4 cm it is clipped to 4 cm. `quality` is the signal_quality per sensor
        (default 100; 1 marks an invalid reading).
        """
        n = len(self.ring)
        if len(distances_m) != n:
            raise ValueError(f"distances_m: expected {n} values (one per sensor), got "
                             f"{len(distances_m)}")
        if quality is not None and len(quality) != n:
            raise ValueError(f"quality: expected {n} values (one per sensor), got {len(quality)}")
        if not 0 <= int(time_boot_ms) <= 0xFFFFFFFF:
            raise ValueError(f"time_boot_ms must be 0..2**32-1, got {time_boot_ms}")
        qualities = [QUALITY_GOOD] * n if quality is None else [int(q) for q in quality]
        for k, q in enumerate(qualities):
            if not 0 <= q <= 100:
                raise ValueError(f"quality[{k}]: signal_quality must be 0..100, got {q}")
        cms = [distance_to_cm(d) for d in distances_m]
        mav = self._mav
        if mav.signing.sign_outgoing:
            return self._scan_frames_pymavlink(int(time_boot_ms), cms, qualities)
        # Packed here rather than by pymavlink (an object, a header and a CRC object per
        # message: ~20 us each): the same bytes, as
        # tests/protocol/test_protocol_ultrasonic_fastpath.py checks against
        # _scan_frames_pymavlink.
        frames: list[bytes] = []
        seq, system, component = mav.seq, mav.srcSystem, mav.srcComponent
        boot = int(time_boot_ms)
        for cm, q, (index, hfov, vfov, qw, qx, qy, qz) in zip(cms, qualities, self._constants,
                                                               strict=True):
            payload = _DISTANCE_SENSOR.pack(
                boot, MIN_DISTANCE_CM, MAX_DISTANCE_CM, cm, mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND,
                index, mavlink.MAV_SENSOR_ROTATION_CUSTOM, COVARIANCE_UNKNOWN, hfov, vfov,
                qw, qx, qy, qz, q)
            # MAVLink 2 drops a payload's trailing zero bytes, keeping at least one.
            payload = payload.rstrip(b"\0") or payload[:1]
            head = _HEADER_V2.pack(mavlink.PROTOCOL_MARKER_V2, len(payload), 0, 0, seq, system,
                                   component, _DISTANCE_SENSOR_ID & 0xFFFF,
                                   _DISTANCE_SENSOR_ID >> 16)
            body = head + payload
            crc = x25crc(body[1:] + _DISTANCE_SENSOR_CRC_EXTRA).crc
            frame = body + _CRC.pack(crc)
            frames.append(frame)
            seq = (seq + 1) % 256
            mav.total_packets_sent += 1
            mav.total_bytes_sent += len(frame)
        mav.seq = seq
        return frames

    def _scan_frames_pymavlink(self, time_boot_ms: int, cms: Sequence[int],
                               qualities: Sequence[int]) -> list[bytes]:
        """scan_frames through pymavlink's own packer (signing on; and the tests' reference)."""
        for k, spec in enumerate(self.ring):
            self._mav.send(
                self._mav.distance_sensor_encode(
                    time_boot_ms=time_boot_ms,
                    min_distance=MIN_DISTANCE_CM,
                    max_distance=MAX_DISTANCE_CM,
                    current_distance=cms[k],
                    type=mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND,
                    id=spec.index,
                    orientation=mavlink.MAV_SENSOR_ROTATION_CUSTOM,
                    covariance=COVARIANCE_UNKNOWN,
                    horizontal_fov=spec.fov,
                    vertical_fov=spec.fov,  # a conical beam: as wide as it is high
                    quaternion=self._quaternions[k],
                    signal_quality=qualities[k],
                )
            )
        return self._sink.take_frames()


_DISTANCE_SENSOR = mavlink.MAVLink_distance_sensor_message.unpacker
_DISTANCE_SENSOR_ID = mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR
_DISTANCE_SENSOR_CRC_EXTRA = bytes([mavlink.MAVLink_distance_sensor_message.crc_extra])
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def distance_to_cm(distance_m: float | None) -> int:
    """A distance in metres as the profile's `current_distance` (cm, 281 = nothing in range)."""
    if distance_m is None or math.isnan(distance_m) or distance_m > MAX_RANGE_M:
        return NOTHING_IN_RANGE_CM
    return min(max(round(distance_m * 100.0), MIN_DISTANCE_CM), MAX_DISTANCE_CM)


class UltrasonicDecoder:
    """Reads the ring's byte stream back into Readings and Heartbeats.

    Tolerant of garbage: framing is MavlinkFramer's, so a corrupt frame costs one byte of
    resynchronisation. `bad_frames` counts candidate frames that failed their checks,
    `skipped_bytes` bytes that were not part of any good frame, `frames` good frames.
    """

    def __init__(self) -> None:
        self._framer = MavlinkFramer()
        self.last_heartbeat_time: float | None = None

    @property
    def bad_frames(self) -> int:
        """Candidate frames that failed their checksum or other checks."""
        return self._framer.bad_frames

    @property
    def skipped_bytes(self) -> int:
        """Bytes that were not part of any good frame."""
        return self._framer.skipped_bytes

    @property
    def frames(self) -> int:
        """Good frames of any message type."""
        return self._framer.frames

    def feed(self, data: bytes, time: float | None = None) -> list[Reading | Heartbeat]:
        """Parse `data` (any chunking); returns the readings and heartbeats it completed.

        `time` is the caller's clock, stamped on heartbeats for board-lost detection.
        """
        out: list[Reading | Heartbeat] = []
        for _, message in self._framer.feed(data):
            item = self._convert(message, time)
            if item is not None:
                out.append(item)
        return out

    def board_lost(self, now: float, timeout: float = BOARD_LOST_AFTER_S) -> bool:
        """True if no heartbeat was fed (with a time) within `timeout` seconds before `now`."""
        return self.last_heartbeat_time is None or now - self.last_heartbeat_time > timeout

    def _convert(self, message: object, time: float | None) -> Reading | Heartbeat | None:
        if isinstance(message, mavlink.MAVLink_heartbeat_message):
            header = message.get_header()
            if time is not None:
                self.last_heartbeat_time = time
            return Heartbeat(system_id=header.srcSystem, component_id=header.srcComponent,
                             time=time)
        if isinstance(message, mavlink.MAVLink_distance_sensor_message):
            return _reading(message)
        return None


def _reading(m: mavlink.MAVLink_distance_sensor_message) -> Reading:
    if m.orientation == mavlink.MAV_SENSOR_ROTATION_CUSTOM:
        bearing = quaternion_to_bearing(m.quaternion)
    elif 0 <= m.orientation < _STANDARD_YAW_ROTATIONS:
        bearing = wrap_angle(-math.radians(45.0 * m.orientation))
    else:
        bearing = None  # pitched or rolled: not a horizontal ring sensor
    in_limits = m.min_distance <= m.current_distance <= m.max_distance + 1
    distance = None if m.current_distance > m.max_distance else m.current_distance / 100.0
    header = m.get_header()
    return Reading(
        sensor_id=m.id,
        bearing=bearing if bearing is not None else math.nan,
        distance_m=distance,
        valid=m.signal_quality != QUALITY_INVALID and in_limits and bearing is not None,
        time_boot_ms=m.time_boot_ms,
        fov=m.horizontal_fov,
        signal_quality=m.signal_quality,
        system_id=header.srcSystem,
        component_id=header.srcComponent,
    )
