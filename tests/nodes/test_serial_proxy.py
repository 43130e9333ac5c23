"""The serial proxy against a pty pair standing in for the Arduino's USB device, with a
separate process writing a real MAVLink stream into it."""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
import tty
from pathlib import Path

import pytest
import zenoh
from support import REPO_ROOT

from hilbench.bus import RunBus, zenoh_config
from hilbench.clock import RealTimeClock
from hilbench.faults.base import Channels
from hilbench.faults.injector import make_channels
from hilbench.nodes.base import RunContext
from hilbench.nodes.serial_proxy import (
    SONAR_REAL,
    SerialProxyNode,
    SerialSpecError,
    parse_serial_spec,
)
from hilbench.protocol.ultrasonic import Reading, UltrasonicDecoder
from hilbench.scenario import load_scenario

REPO = REPO_ROOT

# The "Arduino": a heartbeat a second and a 12-sensor scan every 50 ms, sensor k at
# 0.5 + 0.1 k metres, written into the pty master it was given, for argv[2] seconds.
WRITER = r"""
import os, sys, time
from hilbench.protocol.ultrasonic import UltrasonicEncoder
fd, seconds = int(sys.argv[1]), float(sys.argv[2])
enc = UltrasonicEncoder()
t0 = time.monotonic()
k = 0
while time.monotonic() - t0 < seconds:
    if k % 20 == 0:
        os.write(fd, enc.heartbeat())
    os.write(fd, enc.scan(k * 50, [0.5 + 0.1 * i for i in range(12)]))
    k += 1
    time.sleep(0.05)
os.close(fd)
"""


class Board:
    """A pty whose slave path (behind a stable symlink) is the 'USB device'."""

    def __init__(self, link: Path, seconds: float) -> None:
        self.master, slave = os.openpty()
        tty.setraw(slave)
        path = os.ttyname(slave)
        os.close(slave)  # the proxy opens it by path, as it would /dev/ttyACM0
        tmp = link.with_suffix(".new")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(path)
        tmp.replace(link)
        self.proc = subprocess.Popen([sys.executable, "-c", WRITER, str(self.master),
                                      str(seconds)], pass_fds=(self.master,))

    def finish(self) -> None:
        self.proc.wait(timeout=30)
        os.close(self.master)  # the board is gone: the proxy's reads fail (hang-up)


def _read_dut(fd: int, decoder: UltrasonicDecoder, seconds: float,
              board: Board | None = None) -> list[Reading]:
    """Everything the DUT's side of the pty receives within `seconds` (or, given a board,
    until its writer has finished), decoded."""
    got: list[Reading] = []
    end = time.monotonic() + (30.0 if board is not None else seconds)
    while (left := end - time.monotonic()) > 0:
        if board is not None and board.proc.poll() is not None:
            end = min(end, time.monotonic() + 0.1)
            board = None
        ready, _, _ = select.select([fd], [], [], min(left, 0.05))
        if ready:
            got += [r for r in decoder.feed(os.read(fd, 65536)) if isinstance(r, Reading)]
    return got


def _drain(q, settle: float = 0.3) -> list[dict]:
    """The payloads on a bus queue, after giving Zenoh `settle` seconds to deliver."""
    time.sleep(settle)
    out = []
    while not q.empty():
        out.append(q.get()[1])
    return out


@pytest.fixture()
def rig(tmp_path: Path):
    """A run context with a Zenoh bus and the DUT's pty; yields a factory for proxies."""
    session = zenoh.open(zenoh_config())
    bus = RunBus(session, "hil/test-proxy")
    dut_master, dut_slave = os.openpty()
    tty.setraw(dut_master)
    tty.setraw(dut_slave)
    os.set_blocking(dut_master, False)
    real = bus.queue(SONAR_REAL)
    nodes: list[SerialProxyNode] = []

    def start(link: Path, faults: Channels) -> SerialProxyNode:
        ctx = RunContext(bus=bus, run_dir=tmp_path, scenario=load_scenario(
            REPO / "src" / "hilbench" / "scenarios" / "safety" / "ahead.toml"), seed=0,
            pty_master=dut_master, clock=RealTimeClock(), faults=faults)
        node = SerialProxyNode(str(link), 230400)
        node.start(ctx)
        nodes.append(node)
        return node

    yield start, dut_slave, real
    for n in nodes:
        n.stop()
    bus.close()
    session.close()
    os.close(dut_master)
    os.close(dut_slave)


def test_parse_serial_spec() -> None:
    assert parse_serial_spec("serial:/dev/ttyACM0@115200") == ("/dev/ttyACM0", 115200)
    assert parse_serial_spec("serial:/dev/ttyUSB1") == ("/dev/ttyUSB1", 230400)
    for bad in ("serial:", "usb:/dev/ttyACM0", "serial:/dev/x@fast", "serial:/dev/x@10"):
        with pytest.raises(SerialSpecError, match="--ultrasonic"):
            parse_serial_spec(bad)


def test_missing_device_names_it(rig, tmp_path: Path) -> None:
    start, _dut, _real = rig
    with pytest.raises(FileNotFoundError, match="ttyACM9"):
        start(tmp_path / "ttyACM9", Channels())


def test_passes_the_stream_and_records_it(rig, tmp_path: Path) -> None:
    start, dut, real = rig
    board = Board(tmp_path / "ttyACM0", seconds=1.5)
    node = start(tmp_path / "ttyACM0", Channels())
    readings = _read_dut(dut, UltrasonicDecoder(), 0, board)
    node.step(1.2)
    board.finish()
    ids = {r.sensor_id for r in readings}
    assert ids == set(range(12))
    by_id = {r.sensor_id: r.distance_m for r in readings}
    assert by_id[3] == pytest.approx(0.8, abs=0.011)
    scans = _drain(real)
    full = [s for s in scans if "d" in s and len(s["d"]) == 12]
    assert len(full) >= 25  # 20 Hz for 1.5 s
    assert len(readings) >= 12 * 25
    assert full[-1]["d"][11] == pytest.approx(1.6, abs=0.011)


def test_faults_apply_to_the_real_stream(rig, tmp_path: Path) -> None:
    start, dut, real = rig
    faults = make_channels([{"kind": "sonar_off", "target": "sensor0", "start": 0.0}], seed=1)
    board = Board(tmp_path / "ttyACM0", seconds=1.2)
    node = start(tmp_path / "ttyACM0", faults)
    readings = _read_dut(dut, UltrasonicDecoder(), 0, board)
    node.step(1.0)
    board.finish()
    ids = {r.sensor_id for r in readings}
    assert 0 not in ids and ids == set(range(1, 12))
    # The recorder sees what the board said, sensor 0 included.
    scans = _drain(real)
    assert any(s.get("d") and s["d"][0] is not None for s in scans)


def test_survives_unplug_and_replug(rig, tmp_path: Path) -> None:
    start, dut, real = rig
    link = tmp_path / "ttyACM0"
    first = Board(link, seconds=0.6)
    node = start(link, Channels())
    decoder = UltrasonicDecoder()
    before = _read_dut(dut, decoder, 0, first)
    first.finish()  # unplugged: the pty's master closes, the path goes stale
    gap = _read_dut(dut, decoder, 0.6)
    second = Board(link, seconds=1.0)  # plugged back: the path points at the new device
    after = _read_dut(dut, decoder, 0, second)
    node.step(3.0)
    second.finish()
    assert before and after
    assert len(gap) < len(before)
    events = [p.get("event") for p in _drain(real)]
    assert "unplugged" in events and "plugged" in events
    assert node.unplugs >= 1 and node.reopens >= 1


def test_reading_faults_rewrite_the_real_boards_frames(rig, tmp_path: Path) -> None:
    start, dut, _real = rig
    faults = make_channels([{"kind": "sonar_stuck", "target": "sensor5", "start": 0.0,
                             "value": 0.3},
                            {"kind": "sonar_miss", "target": "sensor7", "start": 0.0}], seed=1)
    board = Board(tmp_path / "ttyACM0", seconds=1.0)
    node = start(tmp_path / "ttyACM0", faults)
    readings = _read_dut(dut, UltrasonicDecoder(), 0, board)
    node.step(1.0)
    board.finish()
    by_id: dict[int, set] = {}
    for r in readings:
        by_id.setdefault(r.sensor_id, set()).add(r.distance_m)
    assert by_id[5] == {0.3} and by_id[7] == {None}
    assert by_id[4] == {0.9} and len(by_id) == 12  # cm on the wire: exact
