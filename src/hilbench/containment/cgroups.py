"""Transient cgroups for one DUT: a cgroup v2 group (membership, freeze, kill) and a pids
group (v1 `pids` hierarchy or a v2 group with the pids controller) for the process limit.

Each is made where this process may make it and skipped cleanly where not (read-only
/sys/fs/cgroup, no cgroup2 mount, no pids controller). Nothing here is left behind: a group
is removed once it is empty.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import time
from dataclasses import dataclass
from pathlib import Path

from hilbench.containment.procfs import read_small

_counter = itertools.count()
#: Prefix of every group the bench makes, so a stale one is recognisable.
GROUP_PREFIX = "hilbench-"


@dataclass(frozen=True)
class Mount:
    """One mounted cgroup hierarchy and this process's place in it."""

    version: int  # 1 or 2
    root: Path  # the mount point
    own: Path  # this process's cgroup in it


def _mounts(mounts_file: str = "/proc/self/mounts") -> list[tuple[str, str, set[str]]]:
    out = []
    try:
        text = Path(mounts_file).read_text()
    except OSError:
        return out
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 4:
            out.append((parts[1].replace("\\040", " "), parts[2], set(parts[3].split(","))))
    return out


def _own_paths() -> tuple[str | None, dict[str, str]]:
    """This process's cgroup: the v2 path, and the v1 path per controller."""
    v2, v1 = None, {}
    with contextlib.suppress(OSError):
        for line in Path("/proc/self/cgroup").read_text().splitlines():
            hid, controllers, path = line.split(":", 2)
            if hid == "0" and controllers == "":
                v2 = path
            for c in controllers.split(","):
                if c:
                    v1[c] = path
    return v2, v1


def find_mounts() -> tuple[Mount | None, Mount | None]:
    """(the cgroup2 hierarchy, the v1 pids hierarchy), each None where absent."""
    v2_path, v1_paths = _own_paths()
    v2 = pids = None
    for point, fstype, opts in _mounts():
        if fstype == "cgroup2" and v2 is None and v2_path is not None:
            v2 = Mount(2, Path(point), Path(point) / v2_path.lstrip("/"))
        elif fstype == "cgroup" and "pids" in opts and pids is None and "pids" in v1_paths:
            pids = Mount(1, Path(point), Path(point) / v1_paths["pids"].lstrip("/"))
    return v2, pids


class Group:
    """One transient cgroup: made on construction (or OSError), removed by `remove()`."""

    def __init__(self, parent: Path, version: int) -> None:
        self.version = version
        self.path = parent / f"{GROUP_PREFIX}{os.getpid()}-{next(_counter)}"
        self.path.mkdir(mode=0o755)
        self.procs_file = os.fsencode(self.path / "cgroup.procs")

    def write(self, name: str, value: str) -> bool:
        try:
            (self.path / name).write_text(value)
            return True
        except OSError:
            return False

    def read(self, name: str) -> str:
        try:
            return read_small(os.fsdecode(self.path / name))
        except OSError:
            return ""

    def has(self, name: str) -> bool:
        return (self.path / name).exists()

    def pids(self) -> list[int]:
        return [int(p) for p in self.read("cgroup.procs").split()]

    def freeze(self, frozen: bool) -> bool:
        """cgroup v2: stop (or restart) every process in the group, so none forks meanwhile."""
        if self.version != 2 or not self.has("cgroup.freeze"):
            return False
        if not self.write("cgroup.freeze", "1" if frozen else "0"):
            return False
        deadline = time.monotonic() + 0.5
        want = f"frozen {1 if frozen else 0}"
        while want not in self.read("cgroup.events") and time.monotonic() < deadline:
            time.sleep(0.005)
        return True

    def kill(self) -> bool:
        """cgroup v2: SIGKILL everything in the group at once (Linux 5.14+)."""
        return self.version == 2 and self.has("cgroup.kill") and self.write("cgroup.kill", "1")

    def remove(self, timeout_s: float = 2.0) -> bool:
        """Remove the group once it is empty (a dying process keeps it busy briefly)."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.path.rmdir()
                return True
            except FileNotFoundError:
                return True
            except OSError:
                if time.monotonic() > deadline:
                    return False
                time.sleep(0.01)


def make_tracking_group(v2: Mount | None) -> Group | None:
    """A cgroup v2 group for the DUT, or None where one cannot be made."""
    if v2 is None:
        return None
    try:
        return Group(v2.own, 2)
    except OSError:
        return None


def make_pids_group(v2_group: Group | None, pids: Mount | None, limit: int) -> Group | None:
    """A group that enforces `limit` processes: the v2 group if it has the pids controller,
    else a v1 pids group; None where neither can be had."""
    if v2_group is not None and v2_group.has("pids.max") and v2_group.write("pids.max",
                                                                            str(limit)):
        return v2_group
    if v2_group is not None:  # the controller may be enabled for the parent's children
        parent = v2_group.path.parent
        try:
            offered = (parent / "cgroup.controllers").read_text(errors="replace").split()
        except OSError:
            offered = []
        if "pids" in offered:
            with contextlib.suppress(OSError):
                (parent / "cgroup.subtree_control").write_text("+pids")
            if v2_group.has("pids.max") and v2_group.write("pids.max", str(limit)):
                return v2_group
    if pids is None:
        return None
    try:
        group = Group(pids.own, 1)
    except OSError:
        return None
    if not group.write("pids.max", str(limit)):
        group.remove()
        return None
    return group


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_stale(mounts: tuple[Mount | None, ...]) -> list[int]:
    """End what a bench killed without its clean-up (SIGKILL, a crash) left running: the
    members of `hilbench-<pid>-<n>` groups whose bench `pid` is gone; remove the groups.
    Returns the processes killed. Groups of benches still running are not touched."""
    import signal

    killed: list[int] = []
    for mount in mounts:
        if mount is None or not mount.own.is_dir():
            continue
        try:
            entries = list(mount.own.iterdir())
        except OSError:
            continue
        for path in entries:
            bench = path.name[len(GROUP_PREFIX):].split("-")[0]
            if not path.name.startswith(GROUP_PREFIX) or not bench.isdigit() or _alive(
                    int(bench)):
                continue
            group = Group.__new__(Group)
            group.version, group.path = mount.version, path
            group.procs_file = os.fsencode(path / "cgroup.procs")
            pids = group.pids()
            group.kill()
            for pid in pids:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGKILL)
            killed += pids
            group.remove(timeout_s=1.0)
    return killed
