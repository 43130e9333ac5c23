"""Helpers shared by the userspace SocketCAN tests (a module name no other suite uses)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hilbench.vcan import protocol


def hub_pid(directory: Path) -> int | None:
    """The pid the namespace's hub wrote, if any."""
    try:
        return int((directory / protocol.PID_NAME).read_text())
    except (OSError, ValueError):
        return None


def pid_alive(pid: int) -> bool:
    """True while `pid` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def require_tool(name: str) -> str:
    """Path of a can-utils tool; fails (not skips) when missing, since CI installs them."""
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} not found: install Debian's can-utils (apt-get install can-utils)")
    return path
