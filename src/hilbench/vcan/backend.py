"""Choosing the CAN backend: kernel vcan where the kernel has it, the userspace hub otherwise.

Both give the same things to the code above: python-can buses for the bench
and a way to start the unmodified DUT on the interfaces. Either way a run's
interfaces are its own: a hub per run, or on the kernel a network namespace
per run (`netns`). Only interfaces the user names and that already exist are
shared with the machine.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import socket
import subprocess
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import can
from can.interfaces.socketcan import SocketcanBus

from hilbench.errors import BadInput
from hilbench.lifecycle import ShutsDownOnExit
from hilbench.vcan import netns, protocol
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
    """True when `name` exists in this process's network namespace (the machine's)."""
    return Path("/sys/class/net", name).exists()


def _ip(*commands: str) -> str | None:
    """Run `ip` commands in one `ip -batch` (in the calling thread's network namespace);
    None, or why they failed."""
    ip = shutil.which("ip")
    if ip is None:
        return "the `ip` command (iproute2) is not installed"
    result = subprocess.run([ip, "-batch", "-"], input="\n".join(commands) + "\n",
                            capture_output=True, text=True, check=False)
    if result.returncode != 0:
        return f"`ip {'; '.join(commands)}` failed: {result.stderr.strip() or result.returncode}"
    return None


def _vcan_commands(name: str) -> list[str]:
    """`ip` commands that create and raise kernel vcan `name`."""
    # MTU 72 so CAN FD works, as on the userspace interfaces.
    return [f"link add {name} type vcan", f"link set {name} mtu 72", f"link set {name} up"]


class _NamespacedSocketcanBus(SocketcanBus):
    """python-can's socketcan bus with every socket in a run's network namespace: the raw
    socket made here, and the broadcast-manager socket that send_periodic() makes later,
    from whichever thread calls it (python-can's hook for that is _get_bcm_socket)."""

    def __init__(self, channel: str, netns_fd: int, **kwargs: Any) -> None:
        self._netns_fd = netns_fd
        with netns.inside(netns_fd):
            super().__init__(channel=channel, **kwargs)

    def _get_bcm_socket(self, channel: str) -> socket.socket:
        with netns.inside(self._netns_fd):
            return super()._get_bcm_socket(channel)


class CanSetup(ShutsDownOnExit):
    """CAN interfaces ready for a run: kernel vcans in a private network namespace,
    existing kernel interfaces, or the userspace hub."""

    def __init__(
        self,
        kind: str,
        names: Sequence[str],
        reason: str,
        namespace: VcanNamespace | None = None,
        netns_fd: int | None = None,
    ) -> None:
        self.kind = kind
        self.names = tuple(names)
        self.reason = reason
        self.namespace = namespace
        self.netns_fd = netns_fd  # the run's own network namespace (kernel), if it has one
        self._closed = False


    def __repr__(self) -> str:
        return f"CanSetup(kind={self.kind!r}, names={self.names!r}, reason={self.reason!r})"

    @property
    def isolated(self) -> bool:
        """True when no other run can hear these interfaces (a hub or network namespace of
        the run's own); False for existing kernel interfaces shared with the machine."""
        return self.namespace is not None or self.netns_fd is not None

    @contextlib.contextmanager
    def inside(self) -> Iterator[None]:
        """The calling thread in the run's CAN world for the block: sockets it opens and
        processes it starts there see the run's interfaces (and only those)."""
        if self.netns_fd is None:
            yield
            return
        with netns.inside(self.netns_fd):
            yield

    def bus(self, channel: str, **kwargs: Any) -> can.BusABC:
        """A python-can bus on `channel`; receive_own_messages, fd, can_filters pass through."""
        if self.namespace is not None:
            return self.namespace.bus(channel, **kwargs)
        if self.netns_fd is not None:
            return _NamespacedSocketcanBus(channel, self.netns_fd, **kwargs)
        return can.Bus(interface="socketcan", channel=channel, **kwargs)

    def child_env(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """Environment for the DUT: the preload for userspace, unchanged for the kernel."""
        if self.namespace is not None:
            return self.namespace.child_env(base)
        return dict(os.environ if base is None else base)

    def popen(self, argv: Sequence[str], **kwargs: Any) -> subprocess.Popen[bytes]:
        """subprocess.Popen with the run's interfaces: in its network namespace, if it has
        one, and with `child_env()` unless env= is given (then it should come from it)."""
        kwargs.setdefault("env", self.child_env())
        with self.inside():
            return subprocess.Popen(list(argv), **kwargs)

    def run(self, argv: Sequence[str], **kwargs: Any) -> subprocess.CompletedProcess[Any]:
        """subprocess.run with the run's interfaces (environment and namespace)."""
        kwargs.setdefault("env", self.child_env())
        with self.inside():
            return subprocess.run(list(argv), **kwargs)

    def bus_load(self, name: str) -> float:
        """Recent bus load of `name`, 0..1 (userspace only: the kernel does not measure it)."""
        if self.namespace is None:
            raise NotImplementedError("bus load is measured by the userspace backend only")
        return self.namespace.bus_load(name)

    def shutdown(self) -> None:
        """Release the interfaces: stop a hub we started; close the run's network namespace,
        which removes the vcans in it. Existing interfaces are left as they were."""
        if self._closed:
            return
        self._closed = True
        if self.namespace is not None:
            self.namespace.shutdown()
        if self.netns_fd is not None:
            os.close(self.netns_fd)


def _open_private_kernel(names: Sequence[str]) -> tuple[CanSetup | None, str]:
    """Kernel vcans `names` in a new network namespace of the run's own."""
    try:
        fd = netns.create()
    except OSError as exc:
        return None, (f"no private network namespace for the run ({exc.strerror}: needs "
                      "CAP_SYS_ADMIN and CAP_NET_ADMIN, e.g. root)")
    with netns.inside(fd):
        # Loopback too, for a DUT that talks to itself over it.
        why = _ip("link set lo up", *(c for name in names for c in _vcan_commands(name)))
    if why is not None:
        os.close(fd)
        return None, f"kernel vcan cannot be created in the run's network namespace: {why}"
    return CanSetup("kernel", names, "kernel vcan in a private network namespace",
                    netns_fd=fd), ""


def _open_existing_kernel(names: Sequence[str]) -> CanSetup:
    """Interfaces the user named and that exist on the machine: used as they are."""
    log.warning("CAN backend: kernel interfaces %s as they are, in the machine's network "
                "namespace: any other program or run on them hears this run's frames (and "
                "this run theirs); keeping runs apart is then up to you", ", ".join(names))
    return CanSetup("kernel", names, "existing kernel interfaces named with --can, shared "
                    "with the machine: not isolated from other runs")


def open_can(
    backend: str = "auto",
    names: Sequence[str] = ("vcan0",),
    directory: Path | None = None,
    *,
    existing: bool = False,
    in_process_hub: bool = False,
) -> CanSetup:
    """Bring up CAN interfaces `names` on `backend` ("auto" | "kernel" | "userspace").

    On the kernel each run gets a network namespace of its own with vcans
    `names` in it. `existing=True` (the user named the interfaces) uses
    interfaces that already exist on the machine as they are, unisolated.
    "auto" takes the kernel where it can be used so and the userspace hub
    otherwise; `.kind` and `.reason` say which and why. `in_process_hub`: a userspace
    hub runs inside this process, turned by hand (lockstep: hilbench.vcan.inproc).
    """
    if backend not in BACKENDS:
        raise ValueError(f"--can-backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    names = tuple(names)
    for name in names:
        protocol.check_ifname(name)
    why_not_kernel = ""
    if backend in ("auto", "kernel"):
        if not kernel_vcan_available():
            why_not_kernel = "the kernel has no CAN support (socket(AF_CAN) fails)"
        elif existing and all(_kernel_iface_exists(n) for n in names):
            return _open_existing_kernel(names)
        else:
            setup, why_not_kernel = _open_private_kernel(names)
            if setup is not None:
                log.info("CAN backend: kernel (%s) in a private network namespace",
                         ", ".join(names))
                return setup
        if backend == "kernel":
            raise BadInput(
                f"--can-backend kernel: {why_not_kernel}; use --can-backend userspace, "
                "run as root, or name interfaces that exist with --can")
    namespace = VcanNamespace(directory, in_process=in_process_hub)
    try:
        namespace.up(*names)
    except BaseException:
        namespace.shutdown()
        raise
    reason = "requested" if backend == "userspace" else why_not_kernel
    hub = "userspace hub in this process" if in_process_hub else "userspace hub"
    where = f"{hub} in {namespace.directory} ({reason})"
    log.info("CAN backend: userspace for %s: %s", ", ".join(names), where)
    return CanSetup("userspace", names, where, namespace)
