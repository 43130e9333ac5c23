"""The ultrasonic stream as a MAVLink telemetry log (.tlog).

A .tlog is what QGroundControl and Mission Planner save and what pymavlink's tools
(mavlogdump.py, mavutil.mavlink_connection) read: each raw MAVLink message preceded by
its receive time as an 8-byte big-endian count of microseconds.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from pymavlink.dialects.v20 import common as mavlink

TLOG_NAME = "ultrasonic.tlog"


_MAGICS = (mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2)
_V2 = mavlink.PROTOCOL_MARKER_V2
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_V2_FIXED = mavlink.HEADER_LEN_V2 + 2  # header and CRC around the payload


def _frame_length(buf: bytes | bytearray, pos: int) -> int | None:
    """Length of the candidate frame at `pos` (a magic byte); None until its header is in."""
    if len(buf) - pos < 3:
        return None
    payload = buf[pos + 1]
    if buf[pos] == mavlink.PROTOCOL_MARKER_V2:
        signed = buf[pos + 2] & mavlink.MAVLINK_IFLAG_SIGNED
        return (mavlink.HEADER_LEN_V2 + payload + 2
                + (mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0))
    return mavlink.HEADER_LEN_V1 + payload + 2


class TlogWriter:
    """Splits a serial byte stream into MAVLink messages and logs each with its time.

    Bytes may arrive in any chunking (a message split over writes is held until it is
    complete) and may contain line noise: a candidate frame that fails pymavlink's checks
    costs one byte of resynchronisation, as in the DUT's receiver, so a stray magic byte
    never swallows the good messages behind it. A message is stamped with the time of the
    write that completed it. `epoch_s` is added to every timestamp: pass the wall time of
    sim t = 0 to give tools real dates, or leave 0 to keep sim time. It may be a callable,
    asked once at the first write, for a clock that is only started after the writer is
    made (e.g. ``lambda: clock.epoch_at_zero``).
    """

    def __init__(self, path: Path, epoch_s: float | Callable[[], float] = 0.0) -> None:
        self.path = Path(path)
        self._epoch = epoch_s
        self.epoch_s: float | None = None if callable(epoch_s) else float(epoch_s)
        self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._mav = mavlink.MAVLink(None)
        self._buf = bytearray()
        self.messages = 0
        self.bad_bytes = 0

    def write(self, timestamp_s: float, data: bytes) -> int:
        """Feed `data` received at `timestamp_s`; returns how many messages it completed."""
        if not timestamp_s >= 0:  # also catches NaN
            raise ValueError(f"timestamp_s must be a time >= 0 in seconds (got {timestamp_s!r})")
        if self.epoch_s is None:
            self.epoch_s = float(self._epoch())  # type: ignore[operator]
        stamp = struct.pack(">Q", round((timestamp_s + self.epoch_s) * 1e6))
        self._buf += data
        buf, pos, done = self._buf, 0, 0
        while pos < len(buf):
            if buf[pos] not in _MAGICS:
                pos += 1
                self.bad_bytes += 1
                continue
            length = _frame_length(buf, pos)
            if length is None or pos + length > len(buf):
                break  # the rest of this candidate is still on the wire
            frame = bytes(buf[pos:pos + length])
            try:
                msg = self._mav.decode(bytearray(frame))
            except (mavlink.MAVError, struct.error, ValueError, IndexError):
                msg = None
            if msg is None or isinstance(msg, mavlink.MAVLink_unknown):
                pos += 1
                self.bad_bytes += 1
                continue
            self._file.write(stamp + frame)
            pos += length
            done += 1
        del buf[:pos]
        self.messages += done
        return done

    def write_frames(self, timestamp_s: float, frames: Sequence[bytes]) -> int:
        """Log whole MAVLink frames packed by pymavlink (an encoder's own output) at `timestamp_s`.

        The same record as ``write(timestamp_s, b"".join(frames))`` without decoding each
        frame again: only each frame's magic byte and length are checked. A frame that does
        not look whole, or bytes of an earlier write still waiting, take the parsing path.
        """
        if self._buf:
            return self.write(timestamp_s, b"".join(frames))
        for f in frames:
            # An unsigned MAVLink 2 frame (what the encoder makes) is checked inline: this
            # runs for every scan. Anything else is measured by _frame_length.
            if len(f) >= 3 and f[0] == _V2 and not f[2] & _SIGNED:
                if len(f) == _V2_FIXED + f[1]:
                    continue
            elif f and f[0] in _MAGICS and _frame_length(f, 0) == len(f):
                continue
            return self.write(timestamp_s, b"".join(frames))
        if not timestamp_s >= 0:  # also catches NaN
            raise ValueError(f"timestamp_s must be a time >= 0 in seconds (got {timestamp_s!r})")
        if self.epoch_s is None:
            self.epoch_s = float(self._epoch())  # type: ignore[operator]
        stamp = struct.pack(">Q", round((timestamp_s + self.epoch_s) * 1e6))
        if frames:
            self._file.write(stamp + stamp.join(frames))
        self.messages += len(frames)
        return len(frames)

    def flush(self) -> None:
        """Push what has been logged to the OS (the runner may call this every step)."""
        self._file.flush()

    def close(self) -> None:
        """Close the log; bytes of an unfinished message are dropped."""
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def export_tlog(run_dir: Path, out: Path | None = None) -> Path:
    """Re-encode a run's recorded sonar scans as the Arduino's stream into a .tlog.

    For runs recorded before the emulator's bytes were teed to a TlogWriter: the scans in
    bus.jsonl go through the same encoder the emulator uses, with a heartbeat each second,
    so the file carries the same messages (not the same bytes if the run dropped any, and
    a reading on a centimetre boundary may differ by 1 cm: the bus rounds to 0.1 mm).
    """
    from hilbench.protocol.ultrasonic import HEARTBEAT_PERIOD_S, UltrasonicEncoder
    from hilbench.recording.bus_log import iter_samples
    from hilbench.world.ring import default_ring

    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / TLOG_NAME
    encoder: UltrasonicEncoder | None = None
    next_heartbeat = 0.0
    with TlogWriter(out) as tlog:
        for key, p in iter_samples(run_dir):
            if key != "sonar/scan":
                continue
            readings = p["d"]
            if encoder is None:
                # The ring size is what was recorded; the default ring supplies the bearings.
                encoder = UltrasonicEncoder(default_ring(count=len(readings)))
            t = float(p["t"])
            while next_heartbeat <= t:
                tlog.write(next_heartbeat, encoder.heartbeat())
                next_heartbeat += HEARTBEAT_PERIOD_S
            tlog.write(t, encoder.scan(round(t * 1000), readings))
    return out
