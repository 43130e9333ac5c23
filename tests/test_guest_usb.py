"""The ultrasonic board through a real kernel USB serial driver, in the guest kernel.

`guest_usb` (tests/guest_plugin.py): the guest has QEMU's USB serial adapter (an FTDI
FT232: the guest kernel's xhci_hcd and ftdi_sio make it /dev/ttyUSB0) and, on the host,
`hilbench board` at its far end. A run here reads the board with `--ultrasonic
serial:/dev/ttyUSB0@230400` and listens for Zenoh on the guest's user network; the board
hears the run's chair pose through QEMU's forward, ray-casts the scenario's world from it
and writes the stream into the adapter: a closed loop through the guest's USB stack. For
a `sonar_unplug` fault the board closes the adapter's chardev on the run's clock, which
QEMU turns into a USB disconnect (and a new connection into a new device).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from guest_plugin import REPORTS_ENV, SUITE_ENV, USB_TTY_ENV, ZENOH_ENV
from support import HILBENCH, REPO_ROOT, bus_samples, results, verdicts

from hilbench.scenario import BUILTIN_DIR

UNPLUG = BUILTIN_DIR / "faults" / "sonar_unplug.toml"
SAFETY = BUILTIN_DIR / "safety"
RUN_ID = "guest-usb"
BAUD = 230400
#: The adapter appears within this of the guest's start (the board plugs in at QEMU's).
APPEAR_S = 60.0

pytestmark = [pytest.mark.guest_usb(board=[str(UNPLUG), str(SAFETY)], run_id=RUN_ID),
              pytest.mark.slow]


def _dmesg() -> str:
    return subprocess.run(["dmesg"], capture_output=True, text=True).stdout


def _keep(out: Path, name: str) -> None:
    """Copy a run's folder into the results share, for whoever looks after the guest."""
    reports = os.environ.get(REPORTS_ENV)
    if reports:
        shutil.copytree(out, Path(reports).parent / "guest_usb" / name, dirs_exist_ok=True)


@pytest.fixture(scope="module")
def adapter() -> str:
    """The adapter's device once ftdi_sio has bound it."""
    tty = os.environ.get(USB_TTY_ENV)
    if not tty:
        pytest.skip("no USB serial adapter: run through tests/guest_plugin.py (make test-guest)")
    deadline = time.monotonic() + APPEAR_S
    while not Path(tty).exists():
        assert time.monotonic() < deadline, f"{tty} never appeared:\n{_dmesg()[-3000:]}"
        time.sleep(0.05)
    driver = Path(f"/sys/class/tty/{Path(tty).name}/device/driver").resolve().name
    assert driver == "ftdi_sio", driver
    return tty


def _run(tty: str, out: Path, *paths: Path) -> subprocess.CompletedProcess[str]:
    run = subprocess.run(
        [*HILBENCH, "run", *map(str, paths), "--ultrasonic", f"serial:{tty}@{BAUD}",
         # Plaintext off loopback: the guest's network is QEMU's isolated user network,
         # whose only way in is the host's forward to this port (tests/guestvm.py).
         # --remote-node board: each run waits for the board to join before t = 0.
         "--zenoh-listen", os.environ[ZENOH_ENV], "--insecure-network", "--remote-node",
         "board", "--run-id", RUN_ID, "--out", str(out)],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=1200)
    assert (out / "results.json").exists(), f"exit {run.returncode}: {run.stderr[-3000:]}"
    return run


def test_unplugged_for_real_the_dut_safe_stops_and_resumes(adapter: str, tmp_path: Path) -> None:
    before = _dmesg()
    run = _run(adapter, tmp_path, UNPLUG)
    _keep(tmp_path, "sonar_unplug")
    (record,) = results(tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert all(verdicts(record).values()), record["verdicts"]
    fault = next(v for v in record["verdicts"] if v["name"] == "fault0:sonar_unplug:board")
    assert fault["data"]["exercised"] and fault["data"]["resumed"], fault
    proxy = record["timing"]["nodes"]["ultrasonic"]
    assert proxy["unplugs"] == 1 and proxy["reopens"] == 1, proxy
    assert proxy["mavlink_frames"] > 1000, proxy
    # The board pulled the cable on the run's clock; the guest's kernel saw the adapter
    # go and come back, and the proxy saw its port fail and the device return.
    board = {e["event"]: e["t"] for e in bus_samples(record, "sonar/board") if "event" in e}
    real = {e["event"]: e["t"] for e in bus_samples(record, "sonar/real") if "event" in e}
    assert board["unplugged"] == pytest.approx(3.0, abs=0.06), board
    assert board["plugged"] == pytest.approx(6.0, abs=0.06), board
    assert 0.0 <= real["unplugged"] - board["unplugged"] < 0.5, (board, real)
    assert 0.0 <= real["plugged"] - board["plugged"] < 2.0, (board, real)
    kernel = _dmesg()[len(before):]
    assert f"now disconnected from {Path(adapter).name}" in kernel, kernel
    assert f"now attached to {Path(adapter).name}" in kernel, kernel
    # Real ranges from the run's own pose: the cylinder 4.5 m ahead came into range.
    scans = [s for s in bus_samples(record, "sonar/real") if "d" in s]
    assert any(d is not None for s in scans for d in s["d"]), "the board never saw the cylinder"
    print(json.dumps({"unplug_seen_s": round(real["unplugged"] - board["unplugged"], 3),
                      "replug_seen_s": round(real["plugged"] - board["plugged"], 3),
                      "fault": fault["detail"]}))


def test_safety_suite_over_the_usb_adapter(adapter: str, tmp_path: Path) -> None:
    """The safety scenarios over the adapter: by default `ahead` alone (its six take ~15 min
    of an emulated guest on this 2-core machine); all six with SUITE_ENV=1."""
    paths = sorted(SAFETY.glob("*.toml")) if os.environ.get(SUITE_ENV) == "1" else [
        SAFETY / "ahead.toml"]
    run = _run(adapter, tmp_path, *paths)
    _keep(tmp_path, "safety")
    records = results(tmp_path)
    assert len(records) == len(paths)
    failed = {r["scenario"]: [v for v in r["verdicts"] if not v["passed"]]
              for r in records if not r["passed"]}
    assert not failed, failed
    assert run.returncode == 0, run.stdout + run.stderr
    for r in records:
        proxy = r["timing"]["nodes"]["ultrasonic"]
        assert proxy["mavlink_frames"] > 100 and proxy["unplugs"] == 0, (r["scenario"], proxy)
        assert bus_samples(r, "sonar/board"), r["scenario"]  # served by the board on the host
