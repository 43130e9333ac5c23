"""MAVLink framing that resynchronises byte by byte, with pymavlink checking each frame.

pymavlink's own parser, on a frame that fails its checksum, drops as many bytes as the
(corrupt) header claimed: a stray 0xFD in line noise can swallow the good frames after it.
MavlinkFramer drops one byte instead and looks for the next magic, so garbage between
frames costs only the garbage. The checksum, CRC_EXTRA and unpacking are pymavlink's.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

_V1_MAGIC = mavlink.PROTOCOL_MARKER_V1
_V2_MAGIC = mavlink.PROTOCOL_MARKER_V2
_V1_HEADER = mavlink.HEADER_LEN_V1  # magic byte included
_V2_HEADER = mavlink.HEADER_LEN_V2
_CHECKSUM_LEN = 2
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED


class MavlinkFramer:
    """Splits a byte stream (any chunking) into checked MAVLink v1/v2 frames of `common`.

    `frames` counts good frames, `bad_frames` candidates that failed (checksum, an id
    outside the dialect, unknown incompatibility flags), `skipped_bytes` bytes that were
    not part of any good frame.
    """

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._buf = bytearray()
        self.frames = 0
        self.bad_frames = 0
        self.skipped_bytes = 0

    @property
    def buffered(self) -> int:
        """Bytes held back as the start of a frame that has not fully arrived."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[tuple[bytes, mavlink.MAVLink_message]]:
        """Adds `data`; returns each frame it completed as (its bytes, pymavlink message)."""
        self._buf += data
        buf = self._buf
        out: list[tuple[bytes, mavlink.MAVLink_message]] = []
        pos = 0
        while True:
            start = _next_magic(buf, pos)
            if start < 0:
                self.skipped_bytes += len(buf) - pos
                pos = len(buf)
                break
            self.skipped_bytes += start - pos
            pos = start
            length = _frame_length(buf, pos)
            if length is None or pos + length > len(buf):
                break  # wait for the rest of this candidate
            frame = bytes(buf[pos : pos + length])
            message = self._check(frame)
            if message is None:
                self.bad_frames += 1
                self.skipped_bytes += 1
                pos += 1
                continue
            pos += length
            self.frames += 1
            out.append((frame, message))
        del buf[:pos]
        return out

    def _check(self, frame: bytes) -> mavlink.MAVLink_message | None:
        if frame[0] == _V2_MAGIC and frame[2] & ~_IFLAG_SIGNED:
            return None  # incompatibility flags we do not understand: not a frame for us
        try:
            message = self._mav.decode(bytearray(frame))
        except (mavlink.MAVError, struct.error, ValueError, IndexError):
            return None
        # pymavlink returns ids outside the dialect unchecked (it has no CRC_EXTRA for
        # them), so they cannot be told from noise.
        if isinstance(message, mavlink.MAVLink_unknown):
            return None
        return message


def _next_magic(buf: bytearray, pos: int) -> int:
    v2 = buf.find(_V2_MAGIC, pos)
    v1 = buf.find(_V1_MAGIC, pos)
    if v1 < 0:
        return v2
    if v2 < 0:
        return v1
    return min(v1, v2)


def _frame_length(buf: bytearray, pos: int) -> int | None:
    """Total length of the candidate frame at `pos`, None until its header has arrived."""
    if len(buf) - pos < 3:
        return None
    payload = buf[pos + 1]
    if buf[pos] == _V2_MAGIC:
        signed = buf[pos + 2] & _IFLAG_SIGNED
        return _V2_HEADER + payload + _CHECKSUM_LEN + (_SIGNATURE_LEN if signed else 0)
    return _V1_HEADER + payload + _CHECKSUM_LEN
