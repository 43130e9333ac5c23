"""Fixtures for the userspace SocketCAN tests: a private namespace per test."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from vcan_helpers import hub_pid, pid_alive

from hilbench.vcan.namespace import VcanNamespace

HERE = Path(__file__).resolve().parent


@pytest.fixture
def namespace() -> Iterator[VcanNamespace]:
    """vcan0 and vcan1 (CAN FD capable) and vcan2 (classic MTU) in a private namespace."""
    ns = VcanNamespace()
    ns.up("vcan0", "vcan1")
    ns.up("vcan2", fd=False)
    pid = hub_pid(ns.directory)
    try:
        yield ns
    finally:
        ns.shutdown()
    assert pid is not None and not pid_alive(pid), "the test's hub outlived its namespace"
    assert not ns.directory.exists()


@pytest.fixture(scope="session")
def semantics_binary() -> Path:
    """tests/vcan/can_semantics.c, built with the project's warning flags (tests/vcan/Makefile)."""
    if shutil.which(os.environ.get("CC") or "cc") is None and shutil.which("gcc") is None:
        pytest.fail("no C compiler: install gcc to build tests/vcan/can_semantics.c")
    subprocess.run(["make", "-s", "-C", str(HERE)], check=True)
    return HERE / "build" / "can_semantics"
