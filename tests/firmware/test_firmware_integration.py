"""The real wheelchair-assist binary on a userspace CAN interface and a pty.

The bench plays joystick, power module (odometry follows the last command)
and the ultrasonic ring (a real MAVLink stream from UltrasonicEncoder on a
pty); every MOTOR_COMMAND the DUT sends is checked against the rules:
condition (7), transparency, Algorithm 1/2 assistance, safe stops and
frame rejection. The DUT binary is the unmodified build; CAN reaches it
through hilbench.vcan's LD_PRELOAD library because this kernel has no vcan.
"""

from __future__ import annotations

import contextlib
import os
import signal
import struct
import subprocess
import threading
import time
import tty
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can
import cantools
import pytest
from make_corpus import crc8_sae_j1850  # written independently of the C
from support import REPO_ROOT

from hilbench.resources import DBC_PATH
from hilbench.world.ring import SENSOR_COUNT

ROOT = REPO_ROOT
FIRMWARE = ROOT / "firmware_stub"
ASSIST = FIRMWARE / "build" / "wheelchair-assist"
PASSTHROUGH = FIRMWARE / "build" / "passthrough-dut"
DBC = cantools.database.load_file(str(DBC_PATH))
IFACE = "vcan0"

vcan_namespace = pytest.importorskip(
    "hilbench.vcan.namespace", reason="hilbench.vcan (userspace SocketCAN) is not importable yet"
)
ultrasonic = pytest.importorskip(
    "hilbench.protocol.ultrasonic", reason="hilbench.protocol.ultrasonic is not importable yet"
)


def velocity_frame(name: str, v_raw: int, w_raw: int, counter: int, corrupt: bool = False) -> bytes:
    """JOYSTICK_DEMAND or ODOMETRY payload via the DBC, with counter and CRC."""
    signals = ("v_d", "w_d") if name == "JOYSTICK_DEMAND" else ("v", "w")
    body = bytearray(DBC.encode_message(
        name, {signals[0]: v_raw, signals[1]: w_raw, "counter": counter, "crc": 0},
        scaling=False,
    ))
    body[7] = crc8_sae_j1850(bytes(body[:7])) ^ (0x5A if corrupt else 0)
    return bytes(body)


@dataclass
class Command:
    """One MOTOR_COMMAND as received, with the demands sent just before it."""

    t: float
    v: int
    w: int
    flags: int
    recent_demands: list[tuple[int, int]]


@dataclass
class Status:
    t: float
    state: int
    faults: int
    nearest_mm: int
    nearest_centideg: int


@dataclass
class World:
    """What the bench feeds the DUT; the threads read it every period."""

    v_d: int = 0
    w_d: int = 0
    joystick_on: bool = True
    odometry_on: bool = True
    sensors_on: bool = True
    heartbeat_on: bool = True
    distances_m: list[float | None] = field(default_factory=lambda: [None] * SENSOR_COUNT)
    corrupt_next: int = 0
    repeat_next: int = 0


class Rig:
    """A running DUT with joystick, power-module and ring threads around it."""

    def __init__(self, ns: object, binary: Path, extra_args: list[str]) -> None:
        self.world = World()
        self.commands: list[Command] = []
        self.statuses: list[Status] = []
        self.bad_frames: list[str] = []
        self._demands: list[tuple[int, int]] = [(0, 0)]
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._last_cmd = (0, 0)
        self._stderr: str | None = None
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no line discipline before the DUT sets its own
        os.set_blocking(self.master, False)
        self.tx = ns.bus(IFACE)
        self.rx = ns.bus(IFACE)
        self.proc = subprocess.Popen(
            [str(binary), "--can", IFACE, "--ultrasonic", os.ttyname(self._slave),
             "--baud", "230400", *extra_args],
            env=ns.child_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        )
        self.encoder = ultrasonic.UltrasonicEncoder()
        self._threads = [threading.Thread(target=f, daemon=True)
                         for f in (self._receive, self._drive, self._ring)]
        for thread in self._threads:
            thread.start()

    # -- threads -----------------------------------------------------------

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.rx.recv(0.05)
            except (can.CanError, OSError):
                time.sleep(0.05)  # interface taken down by the test: wait for reconnect()
                continue
            if msg is None:
                continue
            data = bytes(msg.data)
            now = time.monotonic()
            if msg.arbitration_id not in (0x201, 0x301):
                continue
            if len(data) != 8 or crc8_sae_j1850(data[:7]) != data[7]:
                self.bad_frames.append(f"{msg.arbitration_id:#x} {data.hex()}")
                continue
            if msg.arbitration_id == 0x201:
                v, w, flags = struct.unpack_from("<hhB", data)
                with self._lock:
                    recent = list(self._demands[-3:])
                    self.commands.append(Command(now, v, w, flags, recent))
                    self._last_cmd = (v, w)
            else:
                state, faults, mm, cdeg = struct.unpack_from("<BBHh", data)
                with self._lock:
                    self.statuses.append(Status(now, state, faults, mm, cdeg))

    def _drive(self) -> None:
        joy_counter = 0
        odo_counter = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            world = self.world
            if world.odometry_on:
                v, w = self._last_cmd
                self._send(0x111, velocity_frame("ODOMETRY", v, w, odo_counter))
                odo_counter = (odo_counter + 1) % 256
            if world.joystick_on:
                frame = velocity_frame("JOYSTICK_DEMAND", world.v_d, world.w_d, joy_counter)
                with self._lock:
                    self._demands.append((world.v_d, world.w_d))
                self._send(0x101, frame)
                # Bad frames go out in addition to the good stream, so the
                # demand never goes stale: a corrupted copy with the next
                # counter, and an exact repeat (same counter).
                if world.corrupt_next > 0:
                    world.corrupt_next -= 1
                    self._send(0x101, velocity_frame("JOYSTICK_DEMAND", -world.v_d, 0,
                                                     (joy_counter + 1) % 256, corrupt=True))
                if world.repeat_next > 0:
                    world.repeat_next -= 1
                    self._send(0x101, frame)
                joy_counter = (joy_counter + 1) % 256
            next_t += 0.020
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def _ring(self) -> None:
        started = time.monotonic()
        last_heartbeat = -10.0
        next_t = started
        while not self._stop.is_set():
            now = time.monotonic()
            out = b""
            if self.world.heartbeat_on and now - last_heartbeat >= 1.0:
                out += self.encoder.heartbeat()
                last_heartbeat = now
            if self.world.sensors_on:
                out += self.encoder.scan(int((now - started) * 1000), self.world.distances_m)
            self.write_serial(out)
            next_t += 0.050
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def _send(self, can_id: int, data: bytes) -> None:
        with contextlib.suppress(can.CanError, OSError):
            self.tx.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    # -- helpers for tests ---------------------------------------------------

    def reconnect(self, ns: object) -> None:
        """New bench-side buses after the interface was taken down and up again."""
        old = (self.tx, self.rx)
        self.tx, self.rx = ns.bus(IFACE), ns.bus(IFACE)
        for bus in old:
            with contextlib.suppress(Exception):
                bus.shutdown()

    def write_serial(self, data: bytes) -> None:
        with contextlib.suppress(BlockingIOError):
            os.write(self.master, data)

    def settle(self, seconds: float) -> tuple[list[Command], list[Status]]:
        """Wait, then return what arrived during the second half of the wait."""
        half = time.monotonic() + seconds / 2
        time.sleep(seconds)
        with self._lock:
            return ([c for c in self.commands if c.t >= half],
                    [s for s in self.statuses if s.t >= half])

    def wait_running(self, timeout: float = 5.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            assert self.proc.poll() is None, self.stop()
            with self._lock:
                if self.statuses and self.statuses[-1].state == 1:
                    return
            time.sleep(0.02)
        raise AssertionError(f"DUT never reached running; stderr: {self.stop()}")

    def stop(self) -> str:
        """SIGTERM the DUT, stop the threads, return the DUT's stderr. Idempotent."""
        if self._stderr is not None:
            return self._stderr
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, stderr = self.proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, stderr = self.proc.communicate()
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2)
        self.tx.shutdown()
        self.rx.shutdown()
        os.close(self.master)
        os.close(self._slave)
        self._stderr = stderr
        return stderr


def preserves_intention(demand: int, command: int) -> bool:
    """Condition (7) on one axis, on wire values."""
    return command * demand >= 0 and abs(command) <= abs(demand)


def assert_condition7(commands: list[Command]) -> None:
    for c in commands:
        assert any(preserves_intention(v_d, c.v) and preserves_intention(w_d, c.w)
                   for v_d, w_d in c.recent_demands), c


@pytest.fixture(scope="module")
def built() -> None:
    subprocess.run(["make", "-s", "-C", str(FIRMWARE)], check=True, capture_output=True)


@pytest.fixture
def ns(built: None) -> Iterator[object]:
    with vcan_namespace.VcanNamespace() as namespace:
        namespace.up(IFACE)
        yield namespace


@pytest.fixture
def rig(ns: object) -> Iterator[Rig]:
    r = Rig(ns, ASSIST, [])
    yield r
    r.stop()


def obstacle(sensor: int, distance_m: float) -> list[float | None]:
    distances: list[float | None] = [None] * SENSOR_COUNT
    distances[sensor] = distance_m
    return distances


def test_transparent_when_nothing_in_range(rig: Rig) -> None:
    rig.world.v_d, rig.world.w_d = 400, -250
    rig.wait_running()
    commands, statuses = rig.settle(0.6)
    assert commands and statuses
    assert all((c.v, c.w, c.flags) == (400, -250, 0) for c in commands)
    assert all(s.state == 1 and s.faults == 0 and s.nearest_mm == 0xFFFF for s in statuses)
    assert not rig.bad_frames


def test_longitudinal_assist_slows_and_stops_ahead(rig: Rig) -> None:
    rig.world.v_d = 400
    rig.world.distances_m = obstacle(0, 1.65)  # f = -0.5 with the defaults
    rig.wait_running()
    commands, statuses = rig.settle(0.6)
    assert commands
    assert all(c.v == 200 and c.flags == 0b001 for c in commands)
    assert all(s.nearest_mm == 1650 and s.nearest_centideg == 0 for s in statuses)
    rig.world.distances_m = obstacle(0, 0.40)  # inside d_stop = 0.5 m
    commands, _ = rig.settle(0.6)
    assert commands and all(c.v == 0 and c.flags == 0b001 for c in commands)
    # Backing away from it is the user's call (region 1): untouched.
    rig.world.v_d = -300
    commands, _ = rig.settle(0.6)
    assert commands and all(c.v == -300 and c.flags == 0 for c in commands)
    assert_condition7(rig.commands)


def test_rear_obstacle_assists_only_when_reversing(rig: Rig) -> None:
    rig.world.v_d = 300
    rig.world.distances_m = obstacle(6, 1.65)  # sensor 6 faces backwards
    rig.wait_running()
    commands, statuses = rig.settle(0.6)
    assert commands and all(c.v == 300 and c.flags == 0 for c in commands)  # region 8
    assert all(s.nearest_centideg == 18000 for s in statuses)
    rig.world.v_d = -300
    time.sleep(0.3)  # the chair has to be moving backwards for region 5
    commands, _ = rig.settle(0.6)
    assert commands and all(c.v == -150 and c.flags == 0b001 for c in commands)
    assert_condition7(rig.commands)


def test_lateral_assist_in_the_turning_quadrant(rig: Rig) -> None:
    rig.world.v_d, rig.world.w_d = 300, 600
    rig.world.distances_m = obstacle(2, 1.65)  # 60 deg, Q1: turning left towards it
    rig.wait_running()
    commands, statuses = rig.settle(0.6)
    assert commands and all((c.v, c.w, c.flags) == (300, 300, 0b010) for c in commands)
    assert all(s.nearest_centideg == 6000 for s in statuses)
    rig.world.w_d = -600  # turning right, away from it: untouched
    commands, _ = rig.settle(0.6)
    assert commands and all((c.v, c.w, c.flags) == (300, -600, 0) for c in commands)
    assert_condition7(rig.commands)


def test_joystick_loss_is_a_safe_stop_and_commands_keep_coming(rig: Rig) -> None:
    rig.world.v_d = 400
    rig.wait_running()
    rig.world.joystick_on = False
    commands, statuses = rig.settle(0.8)
    # Without any demand the DUT still commands (at least every 20 ms).
    assert len(commands) >= 5
    assert all((c.v, c.w, c.flags) == (0, 0, 0b100) for c in commands)
    assert statuses and all(s.state == 2 and s.faults & 0b010 for s in statuses)
    rig.world.joystick_on = True
    commands, statuses = rig.settle(0.6)
    assert commands and all((c.v, c.flags) == (400, 0) for c in commands)
    assert statuses and statuses[-1].state == 1


@pytest.mark.parametrize(
    ("silence", "fault_bit"),
    [("odometry_on", 0b0100), ("sensors_on", 0b0001), ("heartbeat_on", 0b1000)],
)
def test_input_loss_is_a_safe_stop(ns: object, silence: str, fault_bit: int) -> None:
    rig = Rig(ns, ASSIST, ["--heartbeat-timeout", "1500"])
    try:
        rig.world.v_d = 400
        rig.wait_running()
        setattr(rig.world, silence, False)
        time.sleep(1.6 if silence == "heartbeat_on" else 0.3)
        commands, statuses = rig.settle(0.6)
        assert commands and all((c.v, c.w, c.flags) == (0, 0, 0b100) for c in commands)
        assert statuses and all(s.state == 2 and s.faults & fault_bit for s in statuses)
    finally:
        rig.stop()


def test_bad_crc_and_repeated_counter_are_rejected_and_reported(rig: Rig) -> None:
    rig.world.v_d = 400
    rig.wait_running()
    with rig._lock:
        before = len(rig.commands)
    rig.world.corrupt_next = 5
    rig.world.repeat_next = 5
    _, statuses = rig.settle(0.6)
    assert statuses and all(s.faults == 0b10000 and s.state == 1 for s in statuses)
    assert all(c.v == 400 and c.flags == 0 for c in rig.commands[before:])
    stderr = rig.stop()
    assert "can_bad_crc=5" in stderr, stderr
    assert "can_repeated_counter=5" in stderr, stderr


def test_garbage_and_floods_do_not_break_condition7(rig: Rig) -> None:
    rig.world.v_d, rig.world.w_d = 400, 300
    rig.world.distances_m = obstacle(1, 1.2)
    rig.wait_running()
    scan = rig.encoder.scan(0, obstacle(0, 0.3))
    for i in range(50):
        junk = bytes((i * 37 + k * 11) & 0xFF for k in range(200))
        rig.write_serial(junk + scan[: 17 + i] + scan[::-1][:40])
        corrupted = bytearray(scan)
        corrupted[(i * 13) % len(corrupted)] ^= 0xFF
        rig.write_serial(bytes(corrupted))
        for can_id, length in ((0x101, 3), (0x101, 8), (0x111, 0), (0x7FF, 8), (0x201, 8)):
            data = bytes((i + k * 29) & 0xFF for k in range(length))
            rig._send(can_id, data)
        time.sleep(0.002)
    rig.settle(0.4)
    assert rig.proc.poll() is None
    assert_condition7(rig.commands)
    stderr = rig.stop()
    assert rig.proc.returncode == 0, stderr
    assert "mavlink_bad_crc=" in stderr and "can_bad_length=" in stderr


def test_sigterm_exits_cleanly_with_stats(rig: Rig) -> None:
    rig.wait_running()
    stderr = rig.stop()
    assert rig.proc.returncode == 0, stderr
    assert "signal 15" in stderr and "motor_commands_sent=" in stderr


def test_passthrough_dut_drives_into_the_obstacle(ns: object) -> None:
    rig = Rig(ns, PASSTHROUGH, [])
    try:
        rig.world.v_d, rig.world.w_d = 500, 100
        rig.world.distances_m = obstacle(0, 0.2)
        rig.wait_running()
        commands, statuses = rig.settle(0.6)
        assert commands and all((c.v, c.w, c.flags) == (500, 100, 0) for c in commands)
        assert statuses and all(s.state == 1 and s.nearest_mm == 0xFFFF for s in statuses)
    finally:
        rig.stop()


def test_dut_survives_the_interface_going_down_and_up(ns: object) -> None:
    rig = Rig(ns, ASSIST, [])
    try:
        rig.world.v_d = 400
        rig.wait_running()
        ns.down(IFACE)
        time.sleep(0.5)
        assert rig.proc.poll() is None
        ns.up(IFACE)
        rig.reconnect(ns)
        time.sleep(1.5)  # the DUT retries its socket once a second
        commands, statuses = rig.settle(0.6)
        assert commands and all((c.v, c.flags) == (400, 0) for c in commands)
        assert statuses and statuses[-1].state == 1
        stderr = rig.stop()
        assert rig.proc.returncode == 0, stderr
        assert "can_reopens=1" in stderr, stderr
    finally:
        rig.stop()


def test_sigint_exits_cleanly(ns: object) -> None:
    rig = Rig(ns, ASSIST, [])
    try:
        rig.wait_running()
        rig.proc.send_signal(signal.SIGINT)
        assert rig.proc.wait(timeout=5) == 0
        assert "signal 2" in rig.stop()
    finally:
        rig.stop()


def test_d_stop_and_d_max_options_reach_the_rules(ns: object) -> None:
    rig = Rig(ns, ASSIST, ["--d-stop", "1.0", "--d-max", "2.0"])
    try:
        rig.world.v_d = 400
        rig.world.distances_m = obstacle(0, 1.5)  # f = (1.5 - 2.0) / (2.0 - 1.0) = -0.5
        rig.wait_running()
        commands, _ = rig.settle(0.6)
        assert commands and all((c.v, c.flags) == (200, 0b001) for c in commands)
        rig.world.distances_m = obstacle(0, 2.2)  # beyond d_max: transparent
        commands, _ = rig.settle(0.6)
        assert commands and all((c.v, c.flags) == (400, 0) for c in commands)
    finally:
        rig.stop()
