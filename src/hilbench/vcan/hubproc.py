"""The native parts (hub binary, preload library) and starting a hub process."""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import time
from pathlib import Path

from hilbench.vcan import protocol

VCAN_DIR = Path(__file__).resolve().parent
BUILD_DIR = VCAN_DIR / "build"
HUB_BINARY = BUILD_DIR / "hilvcan-hub"
PRELOAD_LIBRARY = BUILD_DIR / "libhilvcan.so"
HUB_START_TIMEOUT_S = 5.0
# hilvcan-hub exits 3 when another hub already holds the namespace lock.
EXIT_ALREADY_RUNNING = 3


class VcanError(RuntimeError):
    """The userspace CAN could not be set up; the message says how to fix it."""


def ensure_built() -> None:
    """Build the hub and the preload library if they are missing."""
    if HUB_BINARY.exists() and PRELOAD_LIBRARY.exists():
        return
    result = subprocess.run(
        ["make", "-C", str(VCAN_DIR)], capture_output=True, text=True, check=False
    )
    if result.returncode != 0 or not (HUB_BINARY.exists() and PRELOAD_LIBRARY.exists()):
        raise VcanError(
            f"building the userspace CAN failed (make -C {VCAN_DIR}):\n{result.stderr.strip()}\n"
            "install a C compiler and make, then run `make -C src/hilbench/vcan`"
        )


def preload_library() -> Path:
    """Path of libhilvcan.so, building it if needed."""
    ensure_built()
    return PRELOAD_LIBRARY


def start_hub(
    directory: Path, bitrate: int = protocol.DEFAULT_BITRATE, detach: bool = False
) -> subprocess.Popen | None:
    """Start a hub for `directory` unless one already answers there.

    Returns the new process, or None when a hub was already running. The hub
    exits with this process unless `detach` (the CLI's `up`, whose hub must
    outlive it); its own session keeps terminal signals away from it, and its
    stderr goes to <directory>/hub.log.
    """
    directory = Path(directory)
    protocol.socket_path(directory)  # fail early on a path that is too long
    if protocol.hub_running(directory):
        return None
    ensure_built()
    directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    read_end, write_end = os.pipe()
    try:
        with open(directory / "hub.log", "ab") as log:
            proc = subprocess.Popen(
                [
                    str(HUB_BINARY),
                    "--dir", str(directory),
                    "--bitrate", str(bitrate),
                    "--ready-fd", str(write_end),
                    *([] if detach else ["--watch-pid", str(os.getpid())]),
                ],
                pass_fds=(write_end,),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=log,
                start_new_session=True,
            )
        os.close(write_end)
        write_end = -1
        ready, _, _ = select.select([read_end], [], [], HUB_START_TIMEOUT_S)
        line = os.read(read_end, 64) if ready else b""
    finally:
        os.close(read_end)
        if write_end >= 0:
            os.close(write_end)
    if line.startswith(b"ready"):
        return proc
    status = proc.wait(timeout=HUB_START_TIMEOUT_S) if proc.poll() is None else proc.returncode
    if status == EXIT_ALREADY_RUNNING and _wait_running(directory):
        return None  # lost a start race to another process; its hub serves us
    log_tail = (directory / "hub.log").read_text(errors="replace").strip().splitlines()[-3:]
    raise VcanError(
        f"hilvcan hub for {directory} did not start (exit {status}): " + " / ".join(log_tail)
    )


def _wait_running(directory: Path) -> bool:
    deadline = time.monotonic() + HUB_START_TIMEOUT_S
    while time.monotonic() < deadline:
        if protocol.hub_running(directory):
            return True
        time.sleep(0.02)
    return False


def stop_hub(directory: Path, proc: subprocess.Popen | None = None) -> None:
    """Stop the hub in `directory` (if any) and wait for it to exit."""
    with contextlib.suppress(OSError):
        protocol.shutdown_hub(directory)
    if proc is not None:
        try:
            proc.wait(timeout=HUB_START_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        return
    deadline = time.monotonic() + HUB_START_TIMEOUT_S
    while time.monotonic() < deadline and (Path(directory) / protocol.PID_NAME).exists():
        time.sleep(0.01)
