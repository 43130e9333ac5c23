"""Ultrasonic emulator: the sensor ring ray-cast against the world, written as the
Arduino's MAVLink stream (docs/contracts/ultrasonic-mavlink.md) to the DUT's serial port (a pty)."""

from __future__ import annotations

import math
import os
import struct
from typing import Any

from hilbench import bus as keys
from hilbench.nodes.base import Node, RunContext
from hilbench.nodes.can_nodes import percentiles_ms
from hilbench.protocol.ultrasonic import UltrasonicEncoder
from hilbench.recording.tlog import TLOG_NAME, TlogWriter
from hilbench.world.geometry import World
from hilbench.world.ring import default_ring
from hilbench.world.sonar import SonarRing

SCAN_PERIOD_S = 0.05  # 20 Hz, as in the paper
HEARTBEAT_PERIOD_S = 1.0


class UltrasonicNode(Node):
    """Scans every 50 ms and sends a heartbeat every second."""

    name = "ultrasonic"
    period = SCAN_PERIOD_S
    #: The lockstep clock counts what this node writes to the pty (hilbench.lockstep.seam).
    writes_pty = True

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        chair = ctx.scenario.chair
        self.ring = default_ring(length=chair.length, width=chair.width)
        self.sonar = SonarRing(self.ring)
        self.world: World = ctx.shared_world()
        self.encoder = UltrasonicEncoder(self.ring)
        self.state = ctx.bus.latest(keys.PLANT_STATE)
        self.fd = ctx.pty_master
        self.next_heartbeat = 0.0
        self.bytes_written = 0
        self.dropped_bytes = 0
        self.clock = ctx.clock
        self.scan_sent_at: list[float] = []  # when each scan's bytes left for the pty
        # (time, bytes on the line, the encoder's frames if the bytes are exactly those).
        self._tlog_pending: list[tuple[float, bytes, list[bytes] | None]] = []
        # (pose bits, packed world, readings) of the last scan: a stopped chair in an
        # unchanged world reads the same, so the ray casts are not redone.
        self._last_scan: tuple[bytes, object, Any] | None = None
        # The bytes as they went down the line, for pymavlink's tools (MAVLink .tlog).
        # The epoch is read at first write: the clock starts after the nodes do.
        clock = self.clock
        self.tlog = TlogWriter(ctx.run_dir / TLOG_NAME, epoch_s=lambda: clock.epoch_at_zero)

    def _write(self, frames: list[bytes], t: float) -> None:
        port = self.ctx.port
        fd = port.master if port is not None else self.fd
        if fd is None:
            return
        packed = b"".join(frames)
        data = self.ctx.faults.ultrasonic_bytes(t, packed)
        if not data:
            return
        # Untouched by faults: the .tlog can take the frames without parsing them again.
        self._tlog_pending.append((t, data, frames if data is packed else None))
        if self.clock is not None:  # the DUT takes this step's earlier write (a heartbeat) first
            self.clock.before_input()
        try:
            self.bytes_written += os.write(fd, data)
        except BlockingIOError:
            # The DUT is not reading: a real UART drops bytes rather than waiting.
            self.dropped_bytes += len(data)
        except OSError:
            self.dropped_bytes += len(data)

    def _flush_tlog(self) -> None:
        # Parsing the stream for the .tlog costs ~1 ms: done after the bytes are on the line.
        for t, data, frames in self._tlog_pending:
            if frames is None:
                self.tlog.write(t, data)
            else:
                self.tlog.write_frames(t, frames)
        self._tlog_pending.clear()

    def stop(self) -> None:
        tlog = getattr(self, "tlog", None)
        if tlog is not None:
            self._flush_tlog()
            tlog.close()

    def figures(self) -> dict[str, Any]:
        gaps = [abs(b - a - SCAN_PERIOD_S)
                for a, b in zip(self.scan_sent_at, self.scan_sent_at[1:], strict=False)]
        return {"bytes_written": self.bytes_written, "dropped_bytes": self.dropped_bytes,
                "scan_jitter_ms": percentiles_ms(gaps)}

    def step(self, t: float) -> None:
        plugged = self.ctx.faults.ultrasonic_plugged(t)
        if self.ctx.port is not None:
            self.ctx.port.set_plugged(plugged)  # a hot-pluggable port hangs up
        if not plugged:
            return
        if t >= self.next_heartbeat:
            self._write([self.encoder.heartbeat()], t)
            self.next_heartbeat += HEARTBEAT_PERIOD_S
        s = self.state.get()
        if s is None:
            return
        pose = (s["x"], s["y"], s["heading"])
        key = struct.pack("3d", *pose)  # bitwise: -0.0 and 0.0 are different poses
        pack = self.world.packed()
        last = self._last_scan
        if last is not None and last[0] == key and last[1] is pack:
            distances = last[2]
        else:
            distances = self.sonar.scan(self.world, *pose)
            self._last_scan = (key, pack, distances)
        truth: list[float] = distances.tolist()  # Python floats: float(d) of each, at once
        readings, quality = self.ctx.faults.ultrasonic_readings(
            t, [None if math.isinf(d) else d for d in truth], [100] * len(truth))
        self._write(self.encoder.scan_frames(round(t * 1000), readings, quality), t)
        if self.clock is not None:
            self.scan_sent_at.append(self.clock.now())
        self._flush_tlog()
        self.ctx.bus.put(keys.SONAR_SCAN, {
            "t": round(t, 6),
            "d": [None if r is None else round(r, 4) for r in readings],  # as reported
            "q": quality,
            "truth": [None if math.isinf(d) else round(d, 4) for d in truth],
        })
