"""Simulated hosts: Linux network namespaces joined by a veth pair (`ip netns`, `ip link`).

Used by `hilbench perf remote` and the split-run tests to put the runner and the nodes on
"hosts" with their own addresses, so their traffic crosses a real (virtual) link instead of
loopback. Needs root (or CAP_SYS_ADMIN and CAP_NET_ADMIN) and the `ip` tool.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from collections.abc import Iterator, Sequence
from dataclasses import dataclass


class NetnsUnavailable(RuntimeError):
    """Namespaces cannot be made here; the message says why."""


@dataclass(frozen=True)
class Host:
    """One end of the link: a namespace (None: the namespace this process runs in)."""

    netns: str | None
    address: str  # without the prefix length

    def command(self, argv: Sequence[str]) -> list[str]:
        """`argv` as run on this host."""
        return list(argv) if self.netns is None else ["ip", "netns", "exec", self.netns,
                                                      *argv]


def _ip(*args: str) -> None:
    proc = subprocess.run(["ip", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise NetnsUnavailable(f"`ip {' '.join(args)}` failed: {proc.stderr.strip()}")


def _in(netns: str | None, *args: str) -> None:
    if netns is None:
        _ip(*args)
    else:
        _ip("-n", netns, *args)


@contextlib.contextmanager
def linked_hosts(tag: str, subnet: int, a_netns: bool = True) -> Iterator[tuple[Host, Host]]:
    """Two hosts on 10.231.<subnet>.0/30 (`.1` and `.2`) joined by a veth pair.

    `tag` names the namespaces (`hb-<tag>-a`, `hb-<tag>-b`); with `a_netns` False the first
    host is this process's own namespace. Everything made is removed on exit.
    """
    if shutil.which("ip") is None:
        raise NetnsUnavailable("the `ip` tool (iproute2) is not installed")
    if os.geteuid() != 0:
        raise NetnsUnavailable("network namespaces need root")
    if not 0 <= subnet <= 255:
        raise ValueError(f"subnet {subnet}: 0..255")
    names = [f"hb-{tag}-a" if a_netns else None, f"hb-{tag}-b"]
    veth = (f"hb{tag}a"[:15], f"hb{tag}b"[:15])
    made: list[str] = []
    try:
        for ns in names:
            if ns is not None:
                _ip("netns", "add", ns)
                made.append(ns)
                _in(ns, "link", "set", "lo", "up")
        _ip("link", "add", veth[0], "type", "veth", "peer", "name", veth[1])
        for ns, dev, host in zip(names, veth, (1, 2), strict=True):
            if ns is not None:
                _ip("link", "set", dev, "netns", ns)
            _in(ns, "addr", "add", f"10.231.{subnet}.{host}/30", "dev", dev)
            _in(ns, "link", "set", dev, "up")
        yield Host(names[0], f"10.231.{subnet}.1"), Host(names[1], f"10.231.{subnet}.2")
    finally:
        if names[0] is None:  # the veth end left in this namespace goes with its peer
            subprocess.run(["ip", "link", "del", veth[0]], capture_output=True)
        for ns in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@contextlib.contextmanager
def star_hosts(tag: str, subnet: int, count: int) -> Iterator[tuple[Host, list[Host]]]:
    """A hub host and `count` hosts on one switch: 10.231.<subnet>.0/24, the hub `.1`,
    the others `.2`, `.3`, ... Each is its own namespace (`hb-<tag>-s`, `hb-<tag>-w<i>`);
    the switch is a bridge inside the hub's namespace, so nothing is added to this one.
    Everything made is removed on exit.
    """
    if shutil.which("ip") is None:
        raise NetnsUnavailable("the `ip` tool (iproute2) is not installed")
    if os.geteuid() != 0:
        raise NetnsUnavailable("network namespaces need root")
    if not 0 <= subnet <= 255 or not 1 <= count <= 200:
        raise ValueError(f"subnet {subnet}: 0..255; count {count}: 1..200")
    hub = f"hb-{tag}-s"
    made: list[str] = []
    try:
        _ip("netns", "add", hub)
        made.append(hub)
        _in(hub, "link", "set", "lo", "up")
        _in(hub, "link", "add", "br0", "type", "bridge")
        _in(hub, "addr", "add", f"10.231.{subnet}.1/24", "dev", "br0")
        _in(hub, "link", "set", "br0", "up")
        hosts = []
        for i in range(count):
            ns = f"hb-{tag}-w{i}"
            _ip("netns", "add", ns)
            made.append(ns)
            _in(ns, "link", "set", "lo", "up")
            port, end = f"hb{tag}s{i}"[:15], f"hb{tag}w{i}"[:15]
            _ip("link", "add", port, "type", "veth", "peer", "name", end)
            _ip("link", "set", port, "netns", hub)
            _ip("link", "set", end, "netns", ns)
            _in(hub, "link", "set", port, "master", "br0")
            _in(hub, "link", "set", port, "up")
            _in(ns, "addr", "add", f"10.231.{subnet}.{i + 2}/24", "dev", end)
            _in(ns, "link", "set", end, "up")
            hosts.append(Host(ns, f"10.231.{subnet}.{i + 2}"))
        yield Host(hub, f"10.231.{subnet}.1"), hosts
    finally:
        for ns in reversed(made):  # a namespace's veth ends go with it
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
