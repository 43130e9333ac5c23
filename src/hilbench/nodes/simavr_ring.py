"""The ultrasonic ring board's own firmware on simavr, as the run's ultrasonic node.

`--ultrasonic simavr[:IMAGE]` runs the ATmega2560 image (default: the sketch this
repository builds, firmware_stub/arduino) on a simulated 16 MHz core in a helper process
(`ring_simavr --serve`, firmware_stub/arduino/simavr/ring_simavr.c), talking to this node
over a pipe. When the firmware raises a sensor's trigger the helper asks for the range;
the node ray-casts that sensor's beam from the chair's pose at that instant (the latest
plant state carried to the trigger's time along its v and w) with the emulator's own ray
cast (hilbench.world.sonar), passes it through the run's reading faults, and the helper
times the echo pulse from it. What the firmware sends on USART0 comes back byte by byte,
stamped with the AVR cycle its stop bit ended on, and goes to the DUT's pty through the
stream faults.

Real time: the helper keeps the AVR at 16 MHz on the wall clock by itself and releases
each byte at its own time; a reader thread here answers and forwards at once. Lockstep
(`Clock.steps_devices`): every step runs the AVR up to the step's virtual time, so the
AVR's cycles advance on the run's time and a run repeats bit for bit; bytes reach the
pty at the first step at or after the AVR sent them (at most one 10 ms tick late).
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import queue
import re
import struct
import subprocess
import threading
import time
from pathlib import Path
from typing import IO, Any

from hilbench import bus as keys
from hilbench.errors import BadInput
from hilbench.faults.serial_line import split_frames
from hilbench.nodes.base import Node, RunContext
from hilbench.protocol.ultrasonic import Heartbeat, Reading, UltrasonicDecoder
from hilbench.recording.tlog import TLOG_NAME, TlogWriter
from hilbench.resources import RING_IMAGE_PATH, RING_SIMAVR_PATH
from hilbench.world.ring import default_ring
from hilbench.world.sonar import SonarRing

#: The board's clock (an Arduino Mega 2560).
F_CPU_HZ = 16_000_000
#: Range answers to the helper: nothing within range, and no echo pulse at all.
NOTHING_UM = -1
NO_PULSE_UM = -2
#: Lockstep steps the AVR every bench tick.
STEP_S = 0.01
#: ELF files start so.
ELF_MAGIC = b"\x7fELF"
HELPER_STDERR = "ring_simavr.stderr"
#: The AVR's lag behind the wall clock goes into the run's lateness figures under this name.
LAG_NAME = "ultrasonic.avr"


class SimavrSpecError(ValueError, BadInput):
    """`--ultrasonic simavr[:IMAGE]` names no usable image or the helper is not built."""


def parse_simavr_spec(text: str) -> Path:
    """`simavr` or `simavr:IMAGE` -> the ATmega2560 ELF image to run."""
    m = re.fullmatch(r"simavr(?::(?P<image>.+))?", text.strip())
    if m is None:
        raise SimavrSpecError(f"--ultrasonic {text!r}: use simavr or simavr:IMAGE.elf")
    image = Path(m["image"]).expanduser() if m["image"] else RING_IMAGE_PATH
    if not image.is_file():
        hint = ("build it with `make` (needs gcc-avr, avr-libc and libsimavr-dev; "
                "scripts/setup.sh installs them)" if m["image"] is None
                else "give the path of an ATmega2560 ELF image")
        raise SimavrSpecError(f"--ultrasonic {text}: no image at {image}; {hint}")
    with image.open("rb") as f:
        if f.read(4) != ELF_MAGIC:
            raise SimavrSpecError(f"--ultrasonic {text}: {image} is not an ELF file (give "
                                  "the .elf avr-gcc links, not the .hex)")
    if not RING_SIMAVR_PATH.is_file():
        raise SimavrSpecError(f"--ultrasonic {text}: {RING_SIMAVR_PATH} is missing; run "
                              "`make` with libsimavr-dev installed (scripts/setup.sh)")
    return image


def is_simavr_spec(text: str) -> bool:
    """Whether an --ultrasonic value asks for the simulated board."""
    return text.strip() == "simavr" or text.strip().startswith("simavr:")


def pose_at(state: dict[str, Any], t: float) -> tuple[float, float, float]:
    """The chair's pose at sim time `t`, carried from a plant state along its v and w (an
    arc: the exact path at constant velocities over the few ms in between)."""
    dt = t - float(state["t"])
    x, y, h = float(state["x"]), float(state["y"]), float(state["heading"])
    v, w = float(state.get("v", 0.0)), float(state.get("w", 0.0))
    if dt == 0.0 or (v == 0.0 and w == 0.0):
        return x, y, h
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(h), y + v * dt * math.sin(h), h
    h1 = h + w * dt
    return x + v / w * (math.sin(h1) - math.sin(h)), y - v / w * (math.cos(h1) - math.cos(h)), h1


class SimavrRingNode(Node):
    """The board's firmware on simavr: echoes from the world, its USART0 to the DUT."""

    name = "ultrasonic"
    period = STEP_S
    #: The lockstep clock counts what this node writes to the pty (hilbench.lockstep.seam).
    writes_pty = True

    def __init__(self, image: Path, helper: Path = RING_SIMAVR_PATH) -> None:
        self.image = image
        self.helper = helper
        self.proc: subprocess.Popen[bytes] | None = None
        self.stepped = False
        self.bytes_written = 0
        self.dropped_bytes = 0
        self.triggers = 0
        self.helper_figures: dict[str, float] = {}
        self.crashed: str | None = None
        self._started = False
        self._pending = b""  # bytes of a frame still on the line, while stream faults act
        self._scans: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
        self._decoder = UltrasonicDecoder()
        self._scan: dict[int, Reading] = {}
        self._scan_time_ms: int | None = None
        self._scan_first_t = 0.0  # when the scan's first frame reached the DUT
        self._step_t: float | None = None  # lockstep: bytes reach the pty at this step
        #: per sensor: (trigger time, true range or None) of its recent triggers
        self._truth: dict[int, collections.deque[tuple[float, float | None]]] = {}
        self._last_cast: tuple[bytes, object, list[float]] | None = None
        self._reader: threading.Thread | None = None

    # ------------------------------------------------------------------ set-up

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        chair = ctx.scenario.chair
        self.sonar = SonarRing(default_ring(length=chair.length, width=chair.width))
        self.world = ctx.shared_world()
        self.state = ctx.bus.latest(keys.PLANT_STATE)
        self.fd = ctx.pty_master
        self.clock = ctx.clock
        self.stepped = ctx.clock.steps_devices()
        clock = self.clock
        self.tlog = TlogWriter(ctx.run_dir / TLOG_NAME, epoch_s=lambda: clock.epoch_at_zero)
        self._stderr = (ctx.run_dir / HELPER_STDERR).open("wb")
        self.proc = subprocess.Popen(
            [str(self.helper), str(self.image), "--serve", "stepped" if self.stepped else "paced"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr, bufsize=0)
        self._out: IO[bytes] = self.proc.stdout  # type: ignore[assignment]
        self._in: IO[bytes] = self.proc.stdin  # type: ignore[assignment]

    # ------------------------------------------------------------------ the helper's lines

    def _send(self, line: str) -> None:
        with contextlib.suppress(BrokenPipeError, OSError, ValueError):
            self._in.write(line.encode())

    def _handle(self, line: bytes) -> str:
        """Act on one line from the helper; returns its kind."""
        kind = line[:1].decode()
        if kind == "T":
            _, sensor, cycle = line.split()
            self._send(f"R {int(sensor)} {self._range_um(int(sensor), int(cycle))}\n")
        elif kind == "U":
            _, cycle, data = line.split()
            t = int(cycle) / F_CPU_HZ
            if not self.stepped:
                # How late the AVR's bytes come against the wall clock: an AVR that fell
                # behind makes a slow board, so its lag counts like a late step
                # (TIMING_DEGRADED names it).
                self.clock.note_step(LAG_NAME, t)
            self._bytes(bytes.fromhex(data.decode()), t)
        elif kind == "S":
            for pair in line.decode().split()[1:]:
                key, _, value = pair.partition("=")
                self.helper_figures[key] = float(value)
        elif kind == "X":
            _, state, cycle = line.split()
            self.crashed = (f"the firmware stopped (simavr state {int(state)}) at "
                            f"t={int(cycle) / F_CPU_HZ:.6f} s")
            self._scans.put({"t": round(int(cycle) / F_CPU_HZ, 6), "event": "crashed",
                             "detail": self.crashed})
        return kind

    def _range_um(self, sensor: int, cycle: int) -> int:
        """The answer to a trigger: the range along that sensor's beam at that instant,
        after the run's faults on that sensor."""
        self.triggers += 1
        t = cycle / F_CPU_HZ
        state = self.state.get()
        truth: float | None = None
        if state is not None:
            pose = pose_at(state, t)
            key = struct.pack("3d", *pose)
            pack = self.world.packed()
            last = self._last_cast
            if last is not None and last[0] == key and last[1] is pack:
                distances = last[2]
            else:
                distances = self.sonar.scan(self.world, *pose).tolist()
                self._last_cast = (key, pack, distances)
            d = distances[sensor] if sensor < len(distances) else math.inf
            truth = None if math.isinf(d) else d
        history = self._truth.setdefault(sensor, collections.deque(maxlen=8))
        history.append((t, truth))
        faults = self.ctx.faults
        if faults.sensor_silent(t, sensor):
            return NO_PULSE_UM
        reading, quality = faults.sensor_reading(t, sensor, truth, 100)
        if quality == 1:
            return NO_PULSE_UM
        return NOTHING_UM if reading is None else round(reading * 1e6)

    def _bytes(self, data: bytes, t: float) -> None:
        """Bytes the firmware sent, their last stop bit ending at sim time `t`."""
        self._record(data, t)
        faults = self.ctx.faults
        plugged = faults.ultrasonic_plugged(t)
        port = self.ctx.port
        if port is not None:
            port.set_plugged(plugged)  # a hot-pluggable port hangs up
        if not plugged:
            self._pending = b""
            self.dropped_bytes += len(data)
            return
        if faults.stream_faults(t) or self._pending:
            # Faults on the stream act per frame: hold a frame's bytes until it is whole.
            pieces, self._pending = split_frames(self._pending + data)
            data = b"".join(pieces)
        if data:
            data = faults.ultrasonic_bytes(t, data, silence_sensors=False)
        fd = port.master if port is not None else self.fd
        if not data or fd is None:
            return
        self.tlog.write(t, data)
        try:
            self.bytes_written += os.write(fd, data)
        except OSError:
            # The DUT is not reading: a real UART drops bytes rather than waiting.
            self.dropped_bytes += len(data)

    def _record(self, data: bytes, t: float) -> None:
        """Decode the board's own stream (before stream faults) into sonar/scan samples."""
        for item in self._decoder.feed(data, time=t):
            if isinstance(item, Heartbeat):
                continue
            if item.sensor_id in self._scan or (
                    self._scan_time_ms is not None and item.time_boot_ms != self._scan_time_ms):
                self._flush_scan()
            if not self._scan:
                # The DUT may act on a scan's first reading at once: the scan is dated
                # from then (its 12 frames take ~28 ms on the line), so oracles that ask
                # what the DUT held at a moment count it from its first frame.
                self._scan_first_t = t if self._step_t is None else self._step_t
            self._scan_time_ms = item.time_boot_ms
            self._scan[item.sensor_id] = item
            if len(self._scan) == len(self.sonar.ring):
                self._flush_scan()

    def _flush_scan(self) -> None:
        if not self._scan:
            return
        n = len(self.sonar.ring)
        d: list[float | None] = [None] * n
        q = [1] * n
        truth: list[float | None] = [None] * n
        start = (self._scan_time_ms or 0) / 1000.0
        for k, r in self._scan.items():
            if k >= n:
                continue
            d[k] = None if r.distance_m is None or not r.valid else round(r.distance_m, 4)
            q[k] = r.signal_quality
            # The trigger of this scan: the first at or after the scan's start.
            fired = next((v for tt, v in self._truth.get(k, ()) if tt >= start - 0.002), None)
            truth[k] = None if fired is None else round(fired, 4)
        self._scans.put({"t": round(self._scan_first_t, 6), "d": d, "q": q, "truth": truth,
                         "time_boot_ms": self._scan_time_ms})
        self._scan = {}
        self._scan_time_ms = None

    # ------------------------------------------------------------------ stepping

    def _read_until_done(self) -> None:
        while True:
            line = self._out.readline()
            if not line:
                raise RuntimeError(f"ring_simavr exited (status {self.proc.poll()}); see "
                                   f"{self.ctx.run_dir / HELPER_STDERR}")
            kind = self._handle(line)
            if kind in ("D", "X"):
                return

    def _reader_loop(self) -> None:
        for line in self._out:
            self._handle(line)

    def step(self, t: float) -> None:
        if not self._started:
            self._started = True
            if not self.stepped:
                # CLOCK_MONOTONIC of sim t = 0, which the helper paces cycle 0 to.
                mono = time.monotonic()
                zero_ns = round((mono - self.clock.wall_to_sim(mono)) * 1e9)
                self._reader = threading.Thread(target=self._reader_loop, name="ring-simavr",
                                                daemon=True)
                self._reader.start()
                self._send(f"G {zero_ns}\n")
        if self.stepped and self.crashed is None:
            self._step_t = t
            self._send(f"A {round(t * F_CPU_HZ)}\n")
            self._read_until_done()
        while not self._scans.empty():
            self.ctx.bus.put(keys.SONAR_SCAN, self._scans.get())

    def figures(self) -> dict[str, Any]:
        f = self.helper_figures
        wall = f.get("wall_s", 0.0)
        out: dict[str, Any] = {
            "image": str(self.image), "mode": "stepped" if self.stepped else "paced",
            "bytes_written": self.bytes_written, "dropped_bytes": self.dropped_bytes,
            "triggers": self.triggers, "avr_cycles": int(f.get("cycles", 0)),
            "helper_cpu_s": f.get("cpu_s"), "helper_wall_s": wall,
            "answers_waited": int(f.get("answers_waited", 0)),
            "answer_wait_s": f.get("answer_wait_s"),
            "avr_baud": round(F_CPU_HZ / f["cycles_per_byte"] * 10) if f.get(
                "cycles_per_byte") else None,
        }
        if wall > 0:
            out["cpu_share"] = round(f.get("cpu_s", 0.0) / wall, 4)
            out["cycles_per_wall_s"] = round(f.get("cycles", 0.0) / wall)
        if not self.stepped:
            out.update(late_slices=int(f.get("late_slices", 0)), slices=int(f.get("slices", 0)),
                       max_lag_us=f.get("max_lag_us"), mean_lag_us=f.get("mean_lag_us"))
        if self.crashed:
            out["crashed"] = self.crashed
        return out

    def stop(self) -> None:
        proc, self.proc = self.proc, None
        if proc is None:
            return
        with contextlib.suppress(OSError, ValueError):
            self._in.close()  # end of stdin ends the helper's run; it prints its figures
        if self._reader is not None:
            self._reader.join(timeout=5.0)
        else:
            with contextlib.suppress(OSError, ValueError):
                for line in self._out:
                    self._handle(line)
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        self._stderr.close()
        self._flush_scan()
        while not self._scans.empty():
            self.ctx.bus.put(keys.SONAR_SCAN, self._scans.get())
        self.tlog.close()
