"""Serial proxy: the real ultrasonic Arduino over USB in place of the emulator.

`--ultrasonic serial:/dev/ttyACM0@230400`: a reader thread takes the board's
stream with pyserial, cuts it into whole MAVLink frames, applies the run's
ultrasonic faults to them (reading faults re-encode DISTANCE_SENSOR frames
through ctx.faults.sensor_reading, then ctx.faults.ultrasonic_bytes; nothing
goes through while ctx.faults.ultrasonic_plugged is False) and writes them to the DUT's
pty at once, so the bench adds no step delay. The same bytes, as the board
sent them, are decoded for the recorder and published per scan on
`sonar/real`. When the device goes away (unplugged: read error or the path
vanishing) the proxy closes it and reopens the path every REOPEN_S until it
comes back, publishing `unplugged`/`plugged` events. A hot-pluggable DUT port
(a run with a `sonar_unplug` fault) hangs up while the board is out, whether
it was pulled for real or by the fault, as the board's own port would.
"""

from __future__ import annotations

import contextlib
import os
import queue
import re
import threading
from typing import Any

import serial

from hilbench.errors import BadInput
from hilbench.faults.serial_line import rewrite_reading, split_frames
from hilbench.nodes.base import Node, RunContext
from hilbench.protocol.ultrasonic import DEFAULT_BAUD, Heartbeat, Reading, UltrasonicDecoder

SONAR_REAL = "sonar/real"
#: How often a vanished device path is tried again.
REOPEN_S = 0.2
#: Longest a read waits for the first byte; bounds how fast stop() takes effect.
READ_TIMEOUT_S = 0.05
#: Bytes waiting for the rest of their frame beyond this are junk, not a frame start.
MAX_PENDING = 4096


class SerialSpecError(ValueError, BadInput):
    """`--ultrasonic serial:DEV[@BAUD]` is malformed; the message shows the form. Exits 2."""


class SerialDeviceError(FileNotFoundError, BadInput):
    """The board's device cannot be opened when the run starts. Exits 2."""


def parse_serial_spec(text: str) -> tuple[str, int]:
    """`serial:DEV[@BAUD]` -> (device path, baud); SerialSpecError names the problem."""
    m = re.fullmatch(r"serial:(?P<dev>[^@]+)(?:@(?P<baud>\d+))?", text.strip())
    if m is None:
        raise SerialSpecError(f"--ultrasonic {text!r}: use emulated, simavr[:IMAGE] or "
                              "serial:DEV[@BAUD], e.g. serial:/dev/ttyACM0@230400")
    baud = int(m["baud"]) if m["baud"] else DEFAULT_BAUD
    if not 50 <= baud <= 4_000_000:
        raise SerialSpecError(f"--ultrasonic {text!r}: baud must be 50..4000000 (got {baud})")
    return m["dev"], baud


class SerialProxyNode(Node):
    """Passes the real board's stream to the DUT, with faults, and records what it said."""

    name = "ultrasonic"
    period = 0.05

    def __init__(self, device: str, baud: int = DEFAULT_BAUD) -> None:
        self.device = device
        self.baud = baud
        self.port: serial.Serial | None = None
        self.decoder = UltrasonicDecoder()
        self.scans: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pending = b""
        self._scan: dict[int, Reading] = {}
        self.bytes_in = 0
        self.bytes_out = 0
        self.dropped_bytes = 0
        self.unplugs = 0
        self.reopens = 0
        self.connected = False

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.clock = ctx.clock
        self.fd = ctx.pty_master
        if not self._open(report=True):
            raise SerialDeviceError(f"--ultrasonic serial:{self.device}: cannot open the "
                                    "device; is the board plugged in (ls /dev/ttyACM*)?")
        self._thread = threading.Thread(target=self._run, name="serial-proxy", daemon=True)
        self._thread.start()

    def _now(self) -> float:
        return self.clock.now()

    def _open(self, report: bool = False) -> bool:
        try:
            self.port = serial.Serial(self.device, self.baud, timeout=READ_TIMEOUT_S)
        except (serial.SerialException, OSError):
            if report:
                return False
            self.port = None
            return False
        self.connected = True
        return True

    def _run(self) -> None:
        while not self._stop.is_set():
            self._plug_dut_port()
            if self.port is None:
                if self._stop.wait(REOPEN_S):
                    break
                if self._open():
                    self.reopens += 1
                    self.scans.put({"t": round(self._now(), 6), "event": "plugged"})
                continue
            try:
                data = self.port.read(max(1, self.port.in_waiting))
            except (serial.SerialException, OSError, TypeError):
                # TypeError: pyserial on a pty whose other side hung up reads from fd None.
                self._lost()
                continue
            if data:
                self._forward(data, self._now())

    def _plug_dut_port(self) -> None:
        """The DUT's port is plugged while the board is there and no fault pulls it (a
        `sonar_unplug` fault holds it out for its window even when the board was pulled
        for real as well). Only this thread writes to the port or plugs it: its descriptor
        changes on a replug."""
        port = self.ctx.port
        if port is not None:
            fault_free = self.ctx.faults.ultrasonic_plugged(self._now())
            port.set_plugged(fault_free and self.connected)

    def _lost(self) -> None:
        port, self.port = self.port, None
        self.connected = False
        self._plug_dut_port()
        self.unplugs += 1
        self._pending = b""
        if port is not None:
            with contextlib.suppress(Exception):
                port.close()
        self.scans.put({"t": round(self._now(), 6), "event": "unplugged"})

    def _forward(self, data: bytes, t: float) -> None:
        self.bytes_in += len(data)
        self._record(data, t)
        pieces, rest = split_frames(self._pending + data)
        if len(rest) > MAX_PENDING:
            pieces.append(rest)
            rest = b""
        self._pending = rest
        out = b"".join(pieces)
        if not out:
            return
        if not self.ctx.faults.ultrasonic_plugged(t):
            self.dropped_bytes += len(out)
            return
        faults = self.ctx.faults
        if faults.rewrites_readings(t):
            out = b"".join(rewrite_reading(
                p, lambda k, d, q: faults.sensor_reading(t, k, d, q)) for p in pieces)
        out = faults.ultrasonic_bytes(t, out)
        port = self.ctx.port
        fd = port.master if port is not None else self.fd
        if not out or fd is None:
            return
        try:
            self.bytes_out += os.write(fd, out)
        except (BlockingIOError, OSError):
            # The DUT is not reading: a real UART drops bytes rather than waiting.
            self.dropped_bytes += len(out)

    def _record(self, data: bytes, t: float) -> None:
        for item in self.decoder.feed(data, time=t):
            if isinstance(item, Heartbeat):
                continue
            if item.sensor_id in self._scan:
                self._flush_scan(t)
            self._scan[item.sensor_id] = item

    def _flush_scan(self, t: float) -> None:
        n = max(self._scan) + 1
        d: list[float | None] = [None] * n
        q = [0] * n
        for k, r in self._scan.items():
            d[k] = None if r.distance_m is None or not r.valid else round(r.distance_m, 4)
            q[k] = r.signal_quality
        self.scans.put({"t": round(t, 6), "d": d, "q": q,
                        "board_lost": self.decoder.board_lost(t)})
        self._scan = {}

    def step(self, t: float) -> None:
        while not self.scans.empty():
            self.ctx.bus.put(SONAR_REAL, self.scans.get())

    def figures(self) -> dict[str, Any]:
        return {"device": self.device, "baud": self.baud, "bytes_in": self.bytes_in,
                "bytes_out": self.bytes_out, "dropped_bytes": self.dropped_bytes,
                "unplugs": self.unplugs, "reopens": self.reopens,
                "mavlink_frames": self.decoder.frames, "mavlink_bad": self.decoder.bad_frames}

    def stop(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=2.0)
        port, self.port = self.port, None
        if port is not None:
            with contextlib.suppress(Exception):
                port.close()
        if getattr(self, "ctx", None) is not None:
            self.step(0.0)
