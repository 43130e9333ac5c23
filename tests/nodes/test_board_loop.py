"""`hilbench board` and `hilbench run --ultrasonic serial:` closing the loop on this host.

The adapter here is a stand-in for QEMU's usb-serial device with its chardev a unix
socket (tests/test_guest_usb.py has the real one, in a guest kernel): while the board is
connected to the socket a pty behind a stable link is "the USB device", and the board
closing the connection removes it (its open port hangs up), as QEMU detaches the adapter.
Everything else is the real thing: two processes, Zenoh over TCP, the board's emulator
ray-casting from the run's pose, the serial proxy and the reference controller.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import threading
import time
import tty
from pathlib import Path

import pytest
from support import HILBENCH, REPO_ROOT, bus_samples, degraded, hilbench, results, verdicts

from hilbench.board.line import LineSpecError, parse_line_spec
from hilbench.scenario import BUILTIN_DIR

OPEN_SPACE = BUILTIN_DIR / "basic" / "open_space.toml"

UNPLUG = BUILTIN_DIR / "faults" / "sonar_unplug.toml"


class AdapterStandIn:
    """QEMU's usb-serial as its chardev socket's peer sees it: a connection plugs a device
    (a pty slave behind `link`) in, its end unplugs it; bytes in go to the device."""

    def __init__(self, sock_path: Path, link: Path) -> None:
        self.link = link
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.server.bind(str(sock_path))
        self.server.listen(1)
        self.attaches = 0
        self._stop = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while not self._stop:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            master, slave = os.openpty()
            tty.setraw(slave)
            tmp = self.link.with_suffix(".new")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(os.ttyname(slave))
            tmp.replace(self.link)
            os.close(slave)
            self.attaches += 1
            with conn:
                while data := conn.recv(4096):
                    with contextlib.suppress(OSError):
                        os.write(master, data)
            self.link.unlink(missing_ok=True)
            os.close(master)  # detached: the port that is open on it hangs up

    def close(self) -> None:
        self._stop = True
        self.server.close()


def test_line_spec() -> None:
    assert parse_line_spec("unix:/tmp/x.sock") == Path("/tmp/x.sock")
    with pytest.raises(LineSpecError, match="unix:PATH"):
        parse_line_spec("/dev/ttyUSB0")


def test_bad_board_options_exit_2_naming_the_option(tmp_path: Path) -> None:
    common = [str(UNPLUG), "--run-id", "r1", "--connect", "tcp/127.0.0.1:1",
              "--out", str(tmp_path)]
    for extra, says in ((["--line", "/dev/ttyUSB0"], "--line '/dev/ttyUSB0': give unix:PATH"),
                        (["--line", f"unix:{tmp_path / 'none.sock'}", "--timeout", "0.3"],
                         "nothing listens there"),
                        (["--line", "unix:/x", "--runs", "0"], "--runs 0"),
                        (["--line", "unix:/x", "--run-id", "a/b"], "--run-id 'a/b'")):
        proc = hilbench("board", *common, *extra, timeout=60)
        assert proc.returncode == 2 and says in proc.stderr, (extra, proc.stderr)
        assert "Traceback" not in proc.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_board_closes_the_loop_and_pulls_its_cable(tmp_path: Path) -> None:
    sock, link = tmp_path / "adapter.sock", tmp_path / "ttyUSB0"
    adapter = AdapterStandIn(sock, link)
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    run_id = f"board-loop-{os.getpid()}"
    board = subprocess.Popen([*HILBENCH, "board", str(UNPLUG), "--run-id", run_id,
                              "--connect", endpoint, "--line", f"unix:{sock}",
                              "--out", str(tmp_path / "board"), "--timeout", "60"],
                             cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    try:
        deadline = time.monotonic() + 30
        while not link.exists():
            assert board.poll() is None and time.monotonic() < deadline, board.stdout.read()
            time.sleep(0.05)
        for attempt in range(2):
            out = tmp_path / f"run{attempt}"
            run = subprocess.run(
                [*HILBENCH, "run", str(UNPLUG), "--ultrasonic", f"serial:{link}@230400",
                 "--zenoh-listen", endpoint, "--remote-node", "board", "--run-id", run_id,
                 "--out", str(out), "--repeat-degraded", "0"],
                cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
            (record,) = results(out)
            if not degraded(record) or attempt:
                break
            # A run that fell behind real time is no evidence; the board serves one more.
            board.wait(timeout=30)
            board = subprocess.Popen(board.args, cwd=REPO_ROOT, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        board_log, _ = board.communicate(timeout=30)
    finally:
        if board.poll() is None:
            board.kill()
            board.wait()
        adapter.close()
    assert board.returncode == 0, board_log
    assert run.returncode == 0, run.stdout + run.stderr
    got = verdicts(record)
    assert all(got.values()), record["verdicts"]
    fault = next(v for v in record["verdicts"] if v["name"] == "fault0:sonar_unplug:board")
    assert fault["data"]["exercised"] and fault["data"]["resumed"], fault
    proxy = record["timing"]["nodes"]["ultrasonic"]
    assert proxy["unplugs"] == 1 and proxy["reopens"] == 1, proxy
    assert proxy["mavlink_frames"] > 1000 and proxy["mavlink_bad"] == 0, proxy
    served = json.loads((tmp_path / "board" / "board.json").read_text())
    (served_run,) = served["runs"][-1:]
    assert served_run["unplugged_at"] == [pytest.approx(3.0, abs=0.06)], served_run
    assert served_run["plugged_at"] == [pytest.approx(6.0, abs=0.06)], served_run
    assert adapter.attaches >= 2
    # The board ray-cast the run's world from the run's pose: the cylinder 4.5 m ahead
    # came into range as the chair drove at it, in what the proxy passed to the DUT.
    scans = [p for p in bus_samples(record, "sonar/real") if "d" in p]
    assert any(d is not None for s in scans for d in s["d"]), "the board never saw the cylinder"
    board_events = [p["event"] for p in bus_samples(record, "sonar/board") if "event" in p]
    assert board_events == ["unplugged", "plugged"], board_events



@pytest.mark.slow
def test_board_serves_a_suite_run_after_run(tmp_path: Path) -> None:
    """One `hilbench run` of three scenarios, one board: each run waits for the board
    (`--remote-node board`), which hears each start and serves that scenario."""
    suite = tmp_path / "suite"
    suite.mkdir()
    for name in ("one", "two", "three"):
        text = OPEN_SPACE.read_text().replace("duration = ", "duration = 2 #", 1)
        (suite / f"{name}.toml").write_text(text)
    sock, link = tmp_path / "adapter.sock", tmp_path / "ttyUSB0"
    adapter = AdapterStandIn(sock, link)
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    board = subprocess.Popen([*HILBENCH, "board", str(suite), "--run-id", "suite1",
                              "--connect", endpoint, "--line", f"unix:{sock}",
                              "--out", str(tmp_path / "board"), "--timeout", "60"],
                             cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    try:
        deadline = time.monotonic() + 30
        while not link.exists():
            assert board.poll() is None and time.monotonic() < deadline, board.stdout.read()
            time.sleep(0.05)
        run = subprocess.run(
            [*HILBENCH, "run", str(suite), "--ultrasonic", f"serial:{link}",
             "--zenoh-listen", endpoint, "--remote-node", "board", "--run-id", "suite1",
             "--out", str(tmp_path / "out")],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=180)
        board_log, _ = board.communicate(timeout=30)
    finally:
        if board.poll() is None:
            board.kill()
            board.wait()
        adapter.close()
    records = results(tmp_path / "out")
    assert board.returncode == 0, board_log
    served = json.loads((tmp_path / "board" / "board.json").read_text())
    assert [r["scenario"] for r in served["runs"]] == ["one", "three", "two"], served
    assert served["missed_runs"] == 0
    for r in records:
        if degraded(r):
            continue  # a loaded machine: no evidence either way
        assert r["passed"], (r["scenario"], r["verdicts"], run.stderr)
        proxy = r["timing"]["nodes"]["ultrasonic"]
        # The board keeps its cable in until the last run has let go of the port.
        assert proxy["mavlink_frames"] > 400 and proxy["unplugs"] == 0, (r["scenario"], proxy)
