"""A userspace CAN namespace: one hub, its interfaces, and how to reach them."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import can

from hilbench.lifecycle import ShutsDownOnExit
from hilbench.vcan import hubproc, protocol
from hilbench.vcan.pycan import HilVcanBus


class VcanNamespace(ShutsDownOnExit):
    """Interfaces in one namespace directory, served by one hub process.

    ``directory=None`` makes a fresh private directory that shutdown()
    removes. A hub this namespace starts exits with this process, unless
    ``detach`` (for `hilbench vcan up`, whose hub outlives the command).
    ``in_process`` runs the hub inside this process instead, turned by hand
    (hilbench.vcan.inproc: lockstep runs).
    shutdown() stops the hub only if this namespace started it, so one opened
    on a directory where `hilbench vcan up` already runs a hub leaves it alone.
    """

    def __init__(
        self,
        directory: Path | None = None,
        bitrate: int = protocol.DEFAULT_BITRATE,
        *,
        detach: bool = False,
        in_process: bool = False,
    ) -> None:
        if not isinstance(bitrate, int) or not 0 < bitrate <= 20_000_000:
            raise ValueError(f"bitrate must be 1..20000000 bit/s, got {bitrate!r}")
        self._owns_directory = directory is None
        if directory is None:
            # Short prefix: the hub's socket path must fit in 108 bytes.
            directory = Path(tempfile.mkdtemp(prefix="hvc-"))
        self.directory = Path(directory)
        protocol.socket_path(self.directory)
        self.bitrate = bitrate
        self._detach = detach
        self._hub: subprocess.Popen | None = None
        self._in_process = in_process
        #: The hub this process runs itself (in_process), once up() has opened it.
        self.local_hub: Any = None
        self._closed = False


    def _ensure_hub(self) -> None:
        if self._closed:
            raise hubproc.VcanError(f"namespace {self.directory} is shut down")
        if self._in_process:
            if self.local_hub is None:
                from hilbench.vcan.inproc import InProcessHub

                self.local_hub = InProcessHub(self.directory, self.bitrate)
            return
        if self._hub is not None and self._hub.poll() is None:
            return
        proc = hubproc.start_hub(self.directory, self.bitrate, detach=self._detach)
        if proc is not None:
            self._hub = proc

    def up(self, *names: str, fd: bool = True) -> None:
        """Create interfaces (starting the hub if needed); existing ones are kept."""
        for name in names:
            protocol.check_ifname(name)
        self._ensure_hub()
        for name in names:
            protocol.iface_up(self.directory, name, fd=fd, bitrate=self.bitrate)

    def down(self, *names: str) -> None:
        """Remove interfaces; sockets bound to them get ENODEV. Unknown names are ignored."""
        for name in names:
            protocol.check_ifname(name)
            with contextlib.suppress(OSError):  # no hub or no such interface: already down
                protocol.iface_down(self.directory, name)

    def interfaces(self) -> list[protocol.InterfaceInfo]:
        """The hub's interfaces with their counters (empty when no hub runs)."""
        try:
            return protocol.list_interfaces(self.directory)
        except OSError:
            return []

    def child_env(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """Environment for running an unmodified binary on this namespace's interfaces."""
        env = dict(os.environ if base is None else base)
        lib = str(hubproc.preload_library())
        existing = [p for p in env.get("LD_PRELOAD", "").replace(":", " ").split() if p != lib]
        env["LD_PRELOAD"] = " ".join([lib, *existing])
        env[protocol.DIR_ENV] = str(self.directory)
        return env

    def bus(self, channel: str, **kwargs: Any) -> can.BusABC:
        """A python-can bus on `channel` in this namespace (the hilvcan plugin)."""
        return HilVcanBus(channel=channel, namespace=self.directory, **kwargs)

    def bus_load(self, name: str) -> float:
        """Share of `name`'s bitrate used over the last second, 0..1 (above 1: overloaded)."""
        for info in self.interfaces():
            if info.name == name:
                return info.load
        raise KeyError(f"no interface {name!r} in {self.directory}")

    def peak_bus_load(self, name: str) -> float:
        """Highest load of `name` over any 100 ms since it came up (above 1: a real bus
        would have saturated during that burst)."""
        for info in self.interfaces():
            if info.name == name:
                return info.peak_load
        raise KeyError(f"no interface {name!r} in {self.directory}")

    def inject(self, name: str, msg: can.Message) -> None:
        """Put `msg` on interface `name` as if it came from the wire (no local sender)."""
        from can.interfaces.socketcan.socketcan import build_can_frame

        for info in self.interfaces():
            if info.name == name:
                protocol.inject(self.directory, info.ifindex, build_can_frame(msg))
                return
        raise KeyError(f"no interface {name!r} in {self.directory}")

    def shutdown(self) -> None:
        """Stop the hub this namespace started and remove a private directory. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self.local_hub is not None:
            self.local_hub.close()
            self.local_hub = None
        elif self._hub is not None or self._owns_directory:
            hubproc.stop_hub(self.directory, self._hub)
            self._hub = None
        if self._owns_directory:
            shutil.rmtree(self.directory, ignore_errors=True)
