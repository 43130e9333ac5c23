"""Choosing the CAN backend: kernel vcan where the kernel has it, the userspace hub otherwise.

Both give the same things to the code above: python-can buses for the bench
and an environment for launching the unmodified DUT on the interfaces.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import can

from hilbench.vcan import hubproc, protocol
from hilbench.vcan.namespace import VcanNamespace

BACKENDS = ("auto", "kernel", "userspace")
log = logging.getLogger(__name__)


def _preloaded() -> bool:
    """True when this process itself runs under the hilvcan preload (so AF_CAN is ours)."""
    return "libhilvcan" in os.environ.get("LD_PRELOAD", "")


def kernel_vcan_available() -> bool:
    """True when the kernel can open CAN_RAW sockets (vcan interfaces may still need creating)."""
    if _preloaded() or not hasattr(socket, "AF_CAN"):
        return False
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError:
        return False
    sock.close()
    return True


def _kernel_iface_exists(name: str) -> bool:
    return Path("/sys/class/net", name).exists()


def _create_kernel_vcan(name: str) -> str | None:
    """Create and raise kernel vcan `name`; returns None on success, else why not."""
    ip = shutil.which("ip")
    if ip is None:
        return "the `ip` command (iproute2) is not installed"
    # MTU 72 so CAN FD works, as on the userspace interfaces.
    for cmd in (
        [ip, "link", "add", name, "type", "vcan"],
        [ip, "link", "set", name, "mtu", "72"],
        [ip, "link", "set", name, "up"],
    ):
        result = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if result.returncode != 0:
            return f"`{' '.join(cmd[1:])}` failed: {result.stderr.strip() or result.returncode}"
    return None


class CanSetup:
    """CAN interfaces ready for a run, on the kernel or on the userspace hub."""

    def __init__(
        self,
        kind: str,
        names: Sequence[str],
        reason: str,
        namespace: VcanNamespace | None = None,
        created: Sequence[str] = (),
    ) -> None:
        self.kind = kind
        self.names = tuple(names)
        self.reason = reason
        self.namespace = namespace
        self._created = list(created)
        self._closed = False

    def __enter__(self) -> CanSetup:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.shutdown()

    def __repr__(self) -> str:
        return f"CanSetup(kind={self.kind!r}, names={self.names!r}, reason={self.reason!r})"

    def bus(self, channel: str, **kwargs: Any) -> can.BusABC:
        """A python-can bus on `channel`; receive_own_messages, fd, can_filters pass through."""
        if self.namespace is not None:
            return self.namespace.bus(channel, **kwargs)
        return can.Bus(interface="socketcan", channel=channel, **kwargs)

    def child_env(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """Environment for the DUT: the preload for userspace, unchanged for the kernel."""
        if self.namespace is not None:
            return self.namespace.child_env(base)
        return dict(os.environ if base is None else base)

    def bus_load(self, name: str) -> float:
        """Recent bus load of `name`, 0..1 (userspace only: the kernel does not measure it)."""
        if self.namespace is None:
            raise NotImplementedError("bus load is measured by the userspace backend only")
        return self.namespace.bus_load(name)

    def shutdown(self) -> None:
        """Release the interfaces: stop a hub we started, delete kernel vcans we created."""
        if self._closed:
            return
        self._closed = True
        if self.namespace is not None:
            self.namespace.shutdown()
        ip = shutil.which("ip")
        for name in self._created:
            if ip:
                subprocess.run([ip, "link", "del", name], capture_output=True, check=False)


def _open_kernel(names: Sequence[str]) -> tuple[CanSetup | None, str]:
    if not kernel_vcan_available():
        return None, "the kernel has no CAN support (socket(AF_CAN) fails)"
    created: list[str] = []
    for name in names:
        if _kernel_iface_exists(name):
            continue
        why = _create_kernel_vcan(name)
        if why is not None:
            CanSetup("kernel", names, "", created=created).shutdown()
            return None, f"kernel vcan {name} does not exist and cannot be created: {why}"
        created.append(name)
    return CanSetup("kernel", names, "kernel vcan interfaces", created=created), ""


def open_can(
    backend: str = "auto",
    names: Sequence[str] = ("vcan0",),
    directory: Path | None = None,
) -> CanSetup:
    """Bring up CAN interfaces `names` on `backend` ("auto" | "kernel" | "userspace").

    "auto" takes the kernel where the interfaces exist or can be created and
    the userspace hub otherwise; `.kind` and `.reason` say which and why.
    """
    if backend not in BACKENDS:
        raise ValueError(f"--can-backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    names = tuple(names)
    for name in names:
        protocol.check_ifname(name)
    why_not_kernel = ""
    if backend in ("auto", "kernel"):
        setup, why_not_kernel = _open_kernel(names)
        if setup is not None:
            log.info("CAN backend: kernel (%s)", ", ".join(names))
            return setup
        if backend == "kernel":
            raise hubproc.VcanError(
                f"--can-backend kernel: {why_not_kernel}; use --can-backend userspace "
                "or `modprobe vcan` on a kernel with CAN"
            )
    namespace = VcanNamespace(directory)
    try:
        namespace.up(*names)
    except BaseException:
        namespace.shutdown()
        raise
    reason = "requested" if backend == "userspace" else why_not_kernel
    where = f"userspace hub in {namespace.directory} ({reason})"
    log.info("CAN backend: userspace for %s: %s", ", ".join(names), where)
    return CanSetup("userspace", names, where, namespace)
