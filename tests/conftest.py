"""Shared fixtures: the built C parts the end-to-end tests need."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import guest_plugin
import pytest
from support import REPO_ROOT

# The checkout's own package first, for this process and every `python -m hilbench` it starts,
# whatever else is installed (another worktree's editable install, or a wheel).
_SRC = str(Path(__file__).resolve().parents[1] / "src")
sys.path.insert(0, _SRC)
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (_SRC, os.environ.get("PYTHONPATH")) if p)


def pytest_configure(config: pytest.Config) -> None:
    guest_plugin.register(config)


def _make(directory: str) -> None:
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / directory)], check=True)


@pytest.fixture(scope="session")
def fmu_built() -> Path:
    """The chair FMU, built if needed."""
    _make("fmu")
    return REPO_ROOT / "fmu" / "build" / "wheelchair.fmu"


@pytest.fixture(scope="session")
def firmware_built() -> Path:
    """The firmware build folder (reference controller and test DUTs), built if needed."""
    _make("firmware_stub")
    return REPO_ROOT / "firmware_stub" / "build"


@pytest.fixture(scope="session")
def vcan_built() -> Path:
    """The userspace SocketCAN (hub + preload), built if needed."""
    _make("src/hilbench/vcan")
    return REPO_ROOT / "src" / "hilbench" / "vcan" / "build"


@pytest.fixture(scope="session")
def bench_built(fmu_built: Path, firmware_built: Path, vcan_built: Path) -> Path:
    """Everything an end-to-end run needs."""
    return firmware_built


@pytest.fixture(scope="session")
def runs_out(tmp_path_factory: pytest.TempPathFactory, bench_built: Path) -> Path:
    """The merged --out folder of the two recorded runs."""
    from recorded_runs import recorded_out

    return recorded_out(tmp_path_factory.getbasetemp() / "report-runs", bench_built)


@pytest.fixture
def mavutil_v2():
    """pymavlink's mavutil switched to MAVLink v2 (it picks v1 unless MAVLINK20 is set),
    then restored."""
    from pymavlink import mavutil

    saved_env = os.environ.get("MAVLINK20")
    saved_dialect = mavutil.current_dialect
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("common")
    yield mavutil
    if saved_env is None:
        del os.environ["MAVLINK20"]
    else:
        os.environ["MAVLINK20"] = saved_env
    mavutil.set_dialect(saved_dialect)
