"""The serial line under the ultrasonic stream: MAVLink framing and a UART's view of it.

Byte-level faults act per MAVLink frame (a truncated frame, junk before a
frame, a silent sensor's frames taken out), so the stream is split into
frames first; bytes that are no frame pass through untouched. The wrong-baud
fault does what a real UART does with a line clocked at another rate.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from hilbench.protocol.ultrasonic import MAX_DISTANCE_CM, MIN_DISTANCE_CM, distance_to_cm

_V1_MAGIC = 0xFE
_V2_MAGIC = 0xFD
_V1_OVERHEAD = 8  # magic, len, seq, sys, comp, msgid, 2 checksum
_V2_OVERHEAD = 12  # magic, len, incompat, compat, seq, sys, comp, 3 msgid, 2 checksum
_V2_SIGNATURE = 13
DISTANCE_SENSOR_ID = 132
#: Offset of `id` in DISTANCE_SENSOR's wire payload (u32 time, 3 x u16, type, id).
_DISTANCE_SENSOR_ID_OFFSET = 11


def split_frames(data: bytes) -> tuple[list[bytes], bytes]:
    """Cut a stream into whole MAVLink frames and non-frame runs, in order; returns
    (pieces, rest) where `rest` is an incomplete frame at the end."""
    pieces: list[bytes] = []
    pos = 0
    n = len(data)
    junk_start = 0
    while pos < n:
        b = data[pos]
        if b not in (_V1_MAGIC, _V2_MAGIC):
            pos += 1
            continue
        if pos + 2 >= n:
            break
        length = data[pos + 1]
        if b == _V2_MAGIC:
            size = _V2_OVERHEAD + length + (_V2_SIGNATURE if data[pos + 2] & 0x01 else 0)
        else:
            size = _V1_OVERHEAD + length
        if pos + size > n:
            break
        if pos > junk_start:
            pieces.append(data[junk_start:pos])
        pieces.append(data[pos:pos + size])
        pos += size
        junk_start = pos
    if junk_start < pos:
        pieces.append(data[junk_start:pos])
    return pieces, data[pos:]


def frame_sensor_id(frame: bytes) -> int | None:
    """The sensor id of a DISTANCE_SENSOR frame, None for any other frame or junk."""
    if len(frame) >= 8 and frame[0] == _V1_MAGIC:
        if frame[5] != DISTANCE_SENSOR_ID or len(frame) < 8 + _DISTANCE_SENSOR_ID_OFFSET:
            return None
        return frame[6 + _DISTANCE_SENSOR_ID_OFFSET]
    if len(frame) < _V2_OVERHEAD or frame[0] != _V2_MAGIC:
        return None
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    if msgid != DISTANCE_SENSOR_ID:
        return None
    at = 10 + _DISTANCE_SENSOR_ID_OFFSET
    # MAVLink 2 trims trailing zero bytes of a payload: a trimmed id is 0.
    return frame[at] if at < 10 + frame[1] else 0


def flip_bits(data: bytes, rate: float, rng: np.random.Generator) -> bytes:
    """Flip one random bit in each byte with probability `rate`."""
    if not data or rate <= 0:
        return data
    arr = np.frombuffer(data, dtype=np.uint8).copy()
    hit = rng.random(arr.size) < rate
    if hit.any():
        bits = rng.integers(0, 8, size=int(hit.sum()), dtype=np.uint8)
        arr[hit] ^= (np.uint8(1) << bits).astype(np.uint8)
    return arr.tobytes()


def uart_misread(data: bytes, sent_baud: float, read_baud: float) -> bytes:
    """What a UART at `read_baud` (8N1) reads when the line carries `data` sent back to back
    at `sent_baud`. A byte whose stop bit samples low is a framing error, which a raw Linux
    tty delivers as NUL (no PARMRK/IGNPAR)."""
    if not data:
        return data
    bits = np.ones(len(data) * 10, dtype=np.uint8)
    arr = np.frombuffer(data, dtype=np.uint8)
    frame = bits.reshape(-1, 10)
    frame[:, 0] = 0
    frame[:, 1:9] = (arr[:, None] >> np.arange(8, dtype=np.uint8)) & 1
    t_sent = 1.0 / sent_baud
    t_read = 1.0 / read_baud
    total = bits.size * t_sent

    def level(time: float) -> int:
        i = int(time / t_sent)
        return int(bits[i]) if 0 <= i < bits.size else 1

    out = bytearray()
    # Find falling edges at the sender's bit boundaries (the line only changes there).
    edges = np.flatnonzero((bits[1:] == 0) & (bits[:-1] == 1)) + 1
    edge_times = np.concatenate(([0.0] if bits[0] == 0 else [], edges * t_sent))
    k = 0
    busy_until = -1.0
    while k < len(edge_times):
        edge = float(edge_times[k])
        k += 1
        if edge < busy_until:
            continue
        if level(edge + 0.5 * t_read) != 0:  # a glitch, not a start bit
            continue
        value = 0
        for bit in range(8):
            value |= level(edge + (1.5 + bit) * t_read) << bit
        stop_at = edge + 9.5 * t_read
        out.append(value if level(stop_at) == 1 else 0)
        busy_until = stop_at
        if stop_at > total:
            break
    return bytes(out)


def rewrite_reading(frame: bytes, rewrite: Callable[[int, float | None, int],
                                                     tuple[float | None, int]]) -> bytes:
    """A DISTANCE_SENSOR frame with its distance and quality replaced by
    `rewrite(sensor_id, distance_m or None, signal_quality)`, re-packed with the sender's
    ids and sequence number (so only what a reading fault changes differs). Any other
    frame, or one that does not decode, comes back unchanged."""
    if frame_sensor_id(frame) is None:
        return frame
    try:
        msg = mavlink.MAVLink(None).decode(bytearray(frame))
    except (mavlink.MAVError, struct.error, ValueError, IndexError):
        return frame
    header = msg.get_header()
    in_range = MIN_DISTANCE_CM <= msg.current_distance <= MAX_DISTANCE_CM
    distance = msg.current_distance / 100.0 if in_range else None
    new_distance, quality = rewrite(msg.id, distance, msg.signal_quality)
    msg.current_distance = distance_to_cm(new_distance)
    msg.signal_quality = quality
    packer = mavlink.MAVLink(None, srcSystem=header.srcSystem, srcComponent=header.srcComponent)
    packer.seq = header.seq
    return bytes(msg.pack(packer))
