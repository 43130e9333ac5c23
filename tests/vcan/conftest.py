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
def semantics_binary(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/vcan/can_semantics.c, compiled with the project's warning flags."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler: install gcc to build tests/vcan/can_semantics.c")
    out = tmp_path_factory.mktemp("vcan-c") / "can_semantics"
    subprocess.run(
        [cc, "-std=gnu11", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O1",
         "-o", str(out), str(HERE / "can_semantics.c")],
        check=True,
    )
    return out
