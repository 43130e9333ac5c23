"""The DUT as one unit: it and everything it starts are ended together, and counted.

A unit is the DUT's own session and process group, the bench a child subreaper (orphans the
DUT leaves are re-parented to the bench, not to init), a cgroup v2 group where one can be
made (every descendant, even one that calls setsid(), stays a member; freeze and kill act on
all at once) and a pids group for the process limit. At the end of a run every member gets
SIGTERM, then SIGKILL after a grace period; the report says what was still running, what
ended on SIGTERM and what had to be killed.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import resource
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hilbench.containment import cgroups
from hilbench.containment.limits import DEFAULT_LIMITS, DutLimits
from hilbench.containment.procfs import read_small
from hilbench.interrupt import deferred

#: After SIGTERM, how long the unit's processes get to exit before SIGKILL (the DUT launch
#: contract, docs/contracts/dut-launch.md).
GRACE_S = 3.0
#: After SIGKILL, how long to wait for the last members to go before reporting them.
KILL_WAIT_S = 5.0
#: At most this many processes are named in a report (a fork bomb has hundreds).
REPORT_NAMES = 20
#: A process-table scan (no cgroup) is costly; the watch does one at most this often (s).
SCAN_EVERY_S = 1.0
#: A sampled peak this close to a limit the kernel enforces counts as reaching it.
NEAR_LIMIT = 0.9
PR_SET_CHILD_SUBREAPER = 36
MIB = 1 << 20
_PAGE = os.sysconf("SC_PAGE_SIZE")
_TICK = os.sysconf("SC_CLK_TCK")

_subreaper: bool | None = None


def become_subreaper() -> bool:
    """Make this process a child subreaper (once): orphans of its descendants come here."""
    global _subreaper
    if _subreaper is None:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            _subreaper = libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
        except (OSError, AttributeError):
            _subreaper = False
    return _subreaper


@dataclass
class ProcInfo:
    pid: int
    ppid: int
    pgrp: int
    session: int
    start: int  # clock ticks since boot
    cpu_s: float
    comm: str
    state: str


def read_stat(pid: int) -> ProcInfo | None:
    """/proc/PID/stat, or None when the process is gone."""
    try:
        text = read_small(f"/proc/{pid}/stat")
    except OSError:
        return None
    head, _, tail = text.rpartition(")")
    f = tail.split()
    try:
        return ProcInfo(pid, int(f[1]), int(f[2]), int(f[3]), int(f[19]),
                        (int(f[11]) + int(f[12])) / _TICK, head.partition("(")[2], f[0])
    except (IndexError, ValueError):
        return None


def _all_pids() -> list[int]:
    return [int(n) for n in os.listdir("/proc") if n.isdigit()]


def describe(pid: int) -> str:
    """A process's command line (shortened), or its name."""
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        raw = b""
    cmd = raw.replace(b"\0", b" ").decode(errors="replace").strip()
    if not cmd:
        info = read_stat(pid)
        cmd = f"[{info.comm}]" if info else "?"
    return cmd if len(cmd) <= 120 else cmd[:117] + "..."


@dataclass
class Peaks:
    """The most the unit used of each limited resource, as the watch saw it."""

    processes: int = 0
    memory_mb: float = 0.0  # resident, all members together
    address_space_mb: float = 0.0  # the main process's VmPeak
    open_files: int = 0  # the main process's descriptors
    cpu_s: float = 0.0  # the main process

    def as_dict(self) -> dict[str, float | int]:
        return {"processes": self.processes, "memory_mb": round(self.memory_mb, 1),
                "address_space_mb": round(self.address_space_mb, 1),
                "open_files": self.open_files, "cpu_s": round(self.cpu_s, 3)}


@dataclass
class LimitHit:
    """One limit the DUT reached: which, what was seen, and what the bench did."""

    limit: str
    detail: str
    t: float | None = None
    killed: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {"limit": self.limit, "detail": self.detail, "t": self.t, "killed": self.killed}


@dataclass
class _Ending:
    at_end: list[int] = field(default_factory=list)
    by_term: list[int] = field(default_factory=list)
    killed: list[int] = field(default_factory=list)
    left: list[int] = field(default_factory=list)
    names: dict[int, str] = field(default_factory=dict)


class ProcessUnit:
    """The DUT's processes as one unit. Use `popen_kwargs()` to start it, `started(proc)`,
    `watch(t)` now and then during the run, and `end()` once (returns the report)."""

    def __init__(self, limits: DutLimits = DEFAULT_LIMITS) -> None:
        self.limits = limits
        self.subreaper = become_subreaper()
        self.me = os.getpid()
        v2, pids_mount = cgroups.find_mounts()
        # What a bench that was killed outright (SIGKILL) left running ends now.
        self.stale_killed = cgroups.sweep_stale((v2, pids_mount))
        self.group = cgroups.make_tracking_group(v2)
        self.pids_group = (cgroups.make_pids_group(self.group, pids_mount, limits.processes)
                           if limits.processes is not None else None)
        self.nproc_rlimit: int | None = None
        if limits.processes is not None and self.pids_group is None and os.geteuid() != 0:
            # RLIMIT_NPROC counts every process of the user, so allow for those already there.
            mine = sum(1 for p in _all_pids() if _uid_of(p) == os.geteuid())
            self.nproc_rlimit = mine + limits.processes
        self._join = [g.procs_file for g in {id(g): g for g in (self.group, self.pids_group)
                                             if g is not None}.values()]
        self._rlimits = _rlimits(limits, self.nproc_rlimit)
        self.main: subprocess.Popen[bytes] | None = None
        self.main_pid: int | None = None
        self._main_start = 0
        self._before: set[int] = set()
        self._last_scan = -1e9
        self._scanned: list[int] = []
        self.peaks = Peaks()
        self.hits: list[LimitHit] = []
        self._hit_names: set[str] = set()
        self.report: dict[str, Any] | None = None

    # ---- starting ----

    def method(self) -> str:
        parts = ["session"]
        if self.subreaper:
            parts.append("subreaper")
        if self.group is not None:
            parts.append("cgroup2")
        if self.pids_group is not None:
            parts.append(f"pids-cgroup-v{self.pids_group.version}")
        elif self.nproc_rlimit is not None:
            parts.append("rlimit-nproc")
        return "+".join(parts)

    def popen_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for subprocess.Popen that start the DUT inside the unit."""
        self._before = set(_children_of(self.me))
        return {"start_new_session": True, "preexec_fn": self._in_child}

    def _in_child(self) -> None:
        # Between fork and exec, in the child: join the groups first, so nothing the DUT
        # starts is ever outside them, then take the limits. Only syscalls here.
        for path in self._join:
            fd = os.open(path, os.O_WRONLY)
            try:
                os.write(fd, b"0")
            finally:
                os.close(fd)
        for which, value in self._rlimits:
            resource.setrlimit(which, value)

    def started(self, proc: subprocess.Popen[bytes]) -> None:
        self.main, self.main_pid = proc, proc.pid
        info = read_stat(proc.pid)
        self._main_start = info.start if info else 0

    # ---- membership ----

    def members(self, fresh: bool = True) -> list[int]:
        """Every live process of the unit (main first); zombies are not counted."""
        return list(self._live(fresh))

    def _live(self, fresh: bool, children: list[int] | None = None) -> dict[int, ProcInfo]:
        """`members()` with each one's /proc stat (`children`: the bench's, if just read)."""
        if self.main_pid is None:
            return {}
        if self.group is not None:
            pids = set(self.group.pids())
            if self.pids_group is not None and self.pids_group is not self.group:
                pids |= set(self.pids_group.pids())
            pids |= set(self._adopted(children))
        elif fresh or time.monotonic() - self._last_scan > SCAN_EVERY_S:
            pids = set(self._scan())
            self._scanned, self._last_scan = sorted(pids), time.monotonic()
        else:
            pids = set(self._scanned)
        live = {p: i for p in pids if (i := read_stat(p)) is not None and i.state not in "ZX"}
        return {p: live[p] for p in sorted(live, key=lambda p: (p != self.main_pid, p))}

    def _adopted(self, children: list[int] | None = None) -> list[int]:
        """Children of the bench that the DUT left behind (re-parented: we are a subreaper)."""
        out = []
        for pid in _children_of(self.me) if children is None else children:
            if pid == self.main_pid or pid in self._before:
                continue
            info = read_stat(pid)
            if info is not None and info.start >= self._main_start:
                out.append(pid)
        return out

    def _scan(self) -> list[int]:
        """No cgroup: the main's session and process group, their descendants, and orphans
        re-parented to the bench."""
        infos = [i for p in _all_pids() if (i := read_stat(p)) is not None]
        main = self.main_pid
        found = {i.pid for i in infos if main in (i.session, i.pgrp) or i.pid == main}
        found |= set(self._adopted())
        children: dict[int, list[int]] = {}
        for i in infos:
            children.setdefault(i.ppid, []).append(i.pid)
        todo = list(found)
        while todo:
            for c in children.get(todo.pop(), ()):
                if c not in found:
                    found.add(c)
                    todo.append(c)
        return sorted(found)

    def reap(self, children: list[int] | None = None) -> int:
        """Collect the exit status of adopted orphans, so none stays a zombie; returns how
        many adopted processes are still there (alive or not yet reaped). `children`: the
        bench's, if just read."""
        left = 0
        for pid in _children_of(self.me) if children is None else children:
            if pid == self.main_pid or pid in self._before:
                continue
            info = read_stat(pid)
            if info is None or info.start < self._main_start:
                continue
            left += 1
            if info.state in "ZX":
                with contextlib.suppress(ChildProcessError, OSError):
                    if os.waitpid(pid, os.WNOHANG)[0] == pid:
                        left -= 1
        return left

    # ---- the watch (during the run) ----

    def watch(self, t: float | None = None) -> LimitHit | None:
        """Sample the unit's use; past a limit the bench enforces itself (memory, or
        processes where no cgroup or rlimit does) the whole unit is killed. Returns a new
        hit, if any."""
        if self.main_pid is None or self.report is not None:
            return None
        # Every 0.1 s of sim time, which in lockstep comes every few ms of wall time: each
        # file is read once (the bench's children, each member's stat, the main's status).
        children = _children_of(self.me)
        self.reap(children)
        members = self._live(False, children)
        lim, peaks = self.limits, self.peaks
        peaks.processes = max(peaks.processes, len(members))
        main = self.main_pid
        main_rss, main_peak = _rss_and_peak_kib(main) if main in members else (0, 0)
        rss = (main_rss * 1024 + sum(_rss_bytes(p) for p in members if p != main)) / MIB
        peaks.memory_mb = max(peaks.memory_mb, rss)
        if main in members:
            peaks.address_space_mb = max(peaks.address_space_mb, main_peak / 1024)
            with contextlib.suppress(OSError):
                peaks.open_files = max(peaks.open_files, len(os.listdir(f"/proc/{main}/fd")))
            peaks.cpu_s = max(peaks.cpu_s, members[main].cpu_s)
        new = None
        if lim.memory_mb is not None and rss > lim.memory_mb:
            new = self._hit("memory_mb", f"the DUT's processes held {rss:.0f} MiB of resident "
                                         f"memory, over the limit of {lim.memory_mb} MiB; "
                                         "the bench killed them", t, kill=True)
        if (lim.processes is not None and self.pids_group is None and self.nproc_rlimit is None
                and len(members) > lim.processes):
            new = self._hit("processes", f"the DUT ran {len(members)} processes, over the limit "
                                         f"of {lim.processes}; the bench killed them (no pids "
                                         "cgroup or RLIMIT_NPROC could enforce it here)",
                            t, kill=True) or new
        return new

    def _hit(self, limit: str, detail: str, t: float | None, kill: bool = False
             ) -> LimitHit | None:
        if limit in self._hit_names:
            return None
        hit = LimitHit(limit, detail, None if t is None else round(t, 3), kill)
        self.hits.append(hit)
        self._hit_names.add(limit)
        if kill:
            self._kill_all(self.members())
        return hit

    def _final_hits(self, returncode: int | None) -> None:
        """Limits seen only at the end: pids refused, files, address space, CPU."""
        lim, peaks = self.limits, self.peaks
        if self.pids_group is not None:
            events = self.pids_group.read("pids.events").split()
            refused = int(events[1]) if len(events) >= 2 and events[1].isdigit() else 0
            if refused:
                self._hit("processes", f"the DUT tried to run more than {lim.processes} "
                                       f"processes: {refused} forks refused", None)
        # Refusals are not counted by the kernel: a peak within NEAR_LIMIT of the limit is
        # taken as having reached it (the watch samples every 0.1 s and can miss the top).
        if lim.open_files is not None and peaks.open_files >= NEAR_LIMIT * lim.open_files:
            self._hit("open_files", f"the DUT held up to {peaks.open_files} descriptors open, "
                                    f"at its limit of {lim.open_files} (opens beyond it are "
                                    "refused)", None)
        if (lim.address_space_mb is not None
                and peaks.address_space_mb >= NEAR_LIMIT * lim.address_space_mb):
            self._hit("address_space_mb", f"the DUT's address space peaked at "
                                          f"{peaks.address_space_mb:.0f} MiB of its "
                                          f"{lim.address_space_mb} MiB limit (allocations "
                                          "beyond it refused)", None)
        if lim.cpu_s is not None and (returncode == -signal.SIGXCPU or (
                peaks.cpu_s >= lim.cpu_s and returncode == -signal.SIGKILL)):
            self._hit("cpu_s", f"the DUT used its {lim.cpu_s} s of CPU time and was stopped "
                               f"({'SIGXCPU' if returncode == -signal.SIGXCPU else 'SIGKILL'})",
                      None)

    # ---- the end ----

    def _kill_all(self, pids: list[int]) -> None:
        frozen = self.group.freeze(True) if self.group is not None else False
        for pid in pids:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        if self.group is not None:
            self.group.kill()
        if self.pids_group is not None and self.pids_group is not self.group:
            for pid in self.pids_group.pids():
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGKILL)
        if self.main_pid is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.main_pid, signal.SIGKILL)
        if frozen:
            self.group.freeze(False)

    def _wait_empty(self, timeout_s: float) -> list[int]:
        deadline = time.monotonic() + timeout_s
        while True:
            self._poll_main()
            adopted = self.reap()
            left = self.members()
            if (not left and not adopted) or time.monotonic() >= deadline:
                return left
            time.sleep(0.02)

    def _poll_main(self) -> None:
        if self.main is not None:
            self.main.poll()

    def end(self, grace_s: float = GRACE_S) -> dict[str, Any]:
        """End every process of the unit (SIGTERM, `grace_s`, SIGKILL), remove its groups,
        and return the report (also kept as `.report`)."""
        if self.report is not None:
            return self.report
        with deferred():  # a stop signal must not leave half the unit running
            return self._end(grace_s)

    def _end(self, grace_s: float) -> dict[str, Any]:
        ending = _Ending()
        if self.main_pid is not None:
            self.watch()
            ending.at_end = self.members()
            ending.names = {p: describe(p) for p in ending.at_end[:REPORT_NAMES]}
            for pid in ending.at_end:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGTERM)
            survivors = self._wait_empty(grace_s) if ending.at_end else []
            ending.by_term = [p for p in ending.at_end if p not in survivors]
            if survivors:
                for p in survivors[:REPORT_NAMES]:
                    ending.names.setdefault(p, describe(p))
                self._kill_all(survivors)
                ending.killed = survivors
                ending.left = self._wait_empty(KILL_WAIT_S)
            if self.main is not None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.main.wait(timeout=KILL_WAIT_S)
            self._final_hits(self.main.returncode if self.main is not None else None)
        removed = True
        for g in {id(g): g for g in (self.group, self.pids_group) if g is not None}.values():
            removed = g.remove() and removed
        self.report = self._report(ending, removed)
        return self.report

    def _report(self, e: _Ending, removed: bool) -> dict[str, Any]:
        def named(pids: list[int]) -> list[dict[str, Any]]:
            return [{"pid": p, "cmd": e.names.get(p, "?"), "main": p == self.main_pid}
                    for p in pids[:REPORT_NAMES]]

        return {
            "method": self.method(),
            "limits": self.limits.as_dict(),
            "peaks": self.peaks.as_dict(),
            "limit_hits": [h.as_dict() for h in self.hits],
            "running_at_end": len(e.at_end),
            "ended_by_sigterm": len(e.by_term),
            "killed_count": len(e.killed),
            "killed": named(e.killed),
            "left_behind": [d for d in named(e.at_end) if not d["main"]],
            "left_behind_count": len([p for p in e.at_end if p != self.main_pid]),
            "still_running": named(e.left),
            "groups_removed": removed,
            "stale_killed": self.stale_killed,
        }


def _rlimits(limits: DutLimits, nproc: int | None) -> list[tuple[int, tuple[int, int]]]:
    out: list[tuple[int, tuple[int, int]]] = []

    def cap(which: int, value: int) -> None:
        _soft, hard = resource.getrlimit(which)
        value = value if hard == resource.RLIM_INFINITY else min(value, hard)
        out.append((which, (value, value)))

    if limits.address_space_mb is not None:
        cap(resource.RLIMIT_AS, limits.address_space_mb * MIB)
    if limits.open_files is not None:
        cap(resource.RLIMIT_NOFILE, limits.open_files)
    if nproc is not None:
        cap(resource.RLIMIT_NPROC, nproc)
    if limits.cpu_s is not None:
        # The soft limit sends SIGXCPU (a DUT may catch it); the hard one, 2 s on, SIGKILL.
        _soft, hard = resource.getrlimit(resource.RLIMIT_CPU)
        soft = limits.cpu_s if hard == resource.RLIM_INFINITY else min(limits.cpu_s, hard)
        out.append((resource.RLIMIT_CPU, (soft, soft + 2 if hard == resource.RLIM_INFINITY
                                          else hard)))
    return out


def _children_of(pid: int) -> list[int]:
    """Direct children of `pid` (all its threads' children; for this process, the threads
    that can have any)."""
    out: list[int] = []
    if pid == os.getpid():
        # Children belong to the thread that forked them, and orphans handed to a subreaper
        # go to its first live thread, the main one. Only Python threads fork here (Zenoh's
        # ~30 runtime threads never do), and reading every thread's file was ~0.5 ms a call,
        # a seventh of a lockstep run's wall time.
        tasks = sorted({str(pid)} | {str(t.native_id) for t in threading.enumerate()
                                     if t.native_id is not None})
    else:
        try:
            tasks = os.listdir(f"/proc/{pid}/task")
        except OSError:
            return out
    for tid in tasks:
        with contextlib.suppress(OSError, ValueError):
            out += [int(c) for c in read_small(f"/proc/{pid}/task/{tid}/children").split()]
    return out


def _rss_bytes(pid: int) -> int:
    try:
        return int(read_small(f"/proc/{pid}/statm").split()[1]) * _PAGE
    except (OSError, IndexError, ValueError):
        return 0


_VM_PEAK = re.compile(r"^VmPeak:\s*(\d+)", re.MULTILINE)
_VM_RSS = re.compile(r"^VmRSS:\s*(\d+)", re.MULTILINE)


def _rss_and_peak_kib(pid: int) -> tuple[int, int]:
    """(VmRSS, VmPeak) in KiB from one read of /proc/PID/status ((0, 0) if unknown).
    VmRSS is statm's resident pages, in KiB (the same mm counters)."""
    try:
        text = read_small(f"/proc/{pid}/status")
    except OSError:
        return 0, 0
    rss, peak = _VM_RSS.search(text), _VM_PEAK.search(text)
    return (int(rss.group(1)) if rss else 0), (int(peak.group(1)) if peak else 0)


def _uid_of(pid: int) -> int | None:
    try:
        return os.stat(f"/proc/{pid}").st_uid
    except OSError:
        return None
