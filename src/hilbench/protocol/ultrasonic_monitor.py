"""Prints what an ultrasonic ring board sends: one line per scan, and heartbeat/board-lost events.

For bringing up a real board (or checking a recorded stream) against the profile:

    python -m hilbench.protocol.ultrasonic_monitor /dev/ttyACM0 [--baud 230400]
    python -m hilbench.protocol.ultrasonic_monitor ring.mavlink          # a raw byte file

This is a hardware tool, so it reads the wall clock (time.monotonic) for board-lost detection;
bench nodes take time from the run's clock instead.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TextIO

from hilbench.protocol.ultrasonic import (
    BOARD_LOST_AFTER_S,
    DEFAULT_BAUD,
    Heartbeat,
    Reading,
    UltrasonicDecoder,
)


def format_scan(time_boot_ms: int, readings: Iterable[Reading]) -> str:
    """One scan as a line: board time, then `id@bearing_deg=distance` per sensor."""
    cells = []
    for r in sorted(readings, key=lambda r: r.sensor_id):
        if not r.valid:
            value = "invalid"
        elif r.distance_m is None:
            value = "-"
        else:
            value = f"{r.distance_m:.2f}"
        # + 0.0 turns the -0.0 that atan2 gives for forward into 0.
        bearing = "?" if math.isnan(r.bearing) else f"{math.degrees(r.bearing) + 0.0:+.0f}"
        cells.append(f"{r.sensor_id}@{bearing}={value}")
    return f"t={time_boot_ms} ms  " + " ".join(cells)


def monitor(
    chunks: Iterable[tuple[bytes, float]], out: TextIO, timeout: float = BOARD_LOST_AFTER_S
) -> UltrasonicDecoder:
    """Decodes (bytes, receive time) chunks, writing scan lines and events to `out`."""
    decoder = UltrasonicDecoder()
    pending: dict[int, list[Reading]] = {}
    lost_reported = False
    for data, now in chunks:
        for item in decoder.feed(data, time=now):
            if isinstance(item, Heartbeat):
                if lost_reported:
                    out.write(f"board back: heartbeat from {item.system_id}/"
                              f"{item.component_id}\n")
                lost_reported = False
                continue
            scan = pending.setdefault(item.time_boot_ms, [])
            scan.append(item)
            # A scan is printed when the next one starts (readings carry the scan's start).
            for t in [t for t in pending if t != item.time_boot_ms]:
                out.write(format_scan(t, pending.pop(t)) + "\n")
        if decoder.last_heartbeat_time is not None and not lost_reported and decoder.board_lost(
            now, timeout
        ):
            out.write(f"board lost: no heartbeat for {timeout:g} s\n")
            lost_reported = True
    for t, scan in sorted(pending.items()):
        out.write(format_scan(t, scan) + "\n")
    out.write(
        f"frames {decoder.frames}, bad frames {decoder.bad_frames}, "
        f"skipped bytes {decoder.skipped_bytes}\n"
    )
    return decoder


def _file_chunks(path: Path) -> Iterator[tuple[bytes, float]]:
    with path.open("rb") as f:
        while chunk := f.read(4096):
            yield chunk, time.monotonic()


def _serial_chunks(device: str, baud: int) -> Iterator[tuple[bytes, float]]:
    import serial  # pyserial; imported here so file mode works without a serial stack

    with serial.Serial(device, baudrate=baud, timeout=0.1) as port:
        while True:
            yield port.read(4096), time.monotonic()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m hilbench.protocol.ultrasonic_monitor", description=__doc__.split("\n")[0]
    )
    parser.add_argument("source", help="serial device (/dev/tty...) or a raw byte file")
    parser.add_argument("--baud", type=int, default=DEFAULT_BAUD, help="serial baud rate")
    args = parser.parse_args(argv)
    source = Path(args.source)
    if args.source.startswith("/dev/"):
        chunks = _serial_chunks(args.source, args.baud)
    elif source.is_file():
        chunks = _file_chunks(source)
    else:
        parser.error(f"source: {args.source} is neither a /dev/ device nor a file")
    try:
        monitor(chunks, sys.stdout)
    except KeyboardInterrupt:
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
