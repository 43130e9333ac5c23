"""LockstepClock: the run's virtual time, advanced only when every party is quiescent.

Quiescent means: the bench's own receive hooks have nothing left to take (they
run here, in the stepping thread, in a fixed order), no CAN frame is queued in
the userspace hub either way, no serial byte is on its way to the DUT, and the
DUT sits in an interposed wait (libhiltime.so reports it in the time page).
Then time jumps to the earliest next event: the runner's next tick or the
DUT's own deadline, whichever comes first.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import select
import subprocess
import termios
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hilbench.clock import Clock, LatenessStats, Listening
from hilbench.errors import BadInput
from hilbench.lockstep import page as pg
from hilbench.lockstep.hubquiet import HubQuiet
from hilbench.lockstep.spin import Spin

HERE = Path(__file__).resolve().parent
LIBRARY = HERE / "build" / "libhiltime.so"
NS = 1_000_000_000
#: CLOCK_REALTIME at t = 0 in lockstep: a fixed date (2026-01-01T00:00:00Z), so that
#: recordings carry no wall-clock data and repeat bit for bit.
VIRTUAL_EPOCH_S = 1_767_225_600
#: CLOCK_MONOTONIC at t = 0: well above zero, as on a machine that has been up a while
#: (some programs treat a zero timestamp as "never").
MONO0_S = 1000
#: A DUT that neither blocks in an interposed wait nor exits for this long (wall time)
#: has escaped virtual time: a raw syscall, a blocking read, a busy loop, a vDSO call.
ESCAPE_TIMEOUT_S = 5.0
#: How long a settle spins for a freshly fed DUT to react and block again before asking
#: the hub. Only a cost-saver (a DUT that does not react is found by the ask anyway).
WAKE_WAIT_S = 0.0005
#: How long the DUT may take from exec to its first interposed wait (wall time).
HANDSHAKE_TIMEOUT_S = 10.0


class LockstepError(BadInput):
    """The DUT cannot be run on virtual time (it never attached or never blocks): exit 2."""


def library_path() -> Path:
    """The built preload; a clear error when it has not been built."""
    if not LIBRARY.exists():
        raise LockstepError(f"{LIBRARY} is missing: build it with `make -C src/hilbench/lockstep`")
    return LIBRARY


#: Nodes whose step can put something on its way to the DUT (CAN frames, serial bytes):
#: the runner settles after each of them, so the DUT always takes one sender's input at a
#: time, in the runner's node order, whatever the thread timing.
SETTLE_AFTER = frozenset({"faults", "joystick", "ultrasonic", "power_module"})


class LockstepClock(Clock):
    """Virtual sim time behind the `Clock` interface (hilbench.clock)."""

    mode = "lockstep"

    def __init__(self, directory: Path, escape_timeout_s: float = ESCAPE_TIMEOUT_S,
                 handshake_timeout_s: float = HANDSHAKE_TIMEOUT_S) -> None:
        directory.mkdir(parents=True, exist_ok=True)
        self.directory = directory
        self.page = pg.TimePage(directory / "time.page", VIRTUAL_EPOCH_S * NS, MONO0_S * NS)
        self._wake_path = directory / "time.wake"
        self._notify_path = directory / "time.notify"
        for p in (self._wake_path, self._notify_path):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
            os.mkfifo(p, 0o600)
        # O_RDWR: a FIFO opened this way never blocks and never sees EOF.
        self._wake = os.open(self._wake_path, os.O_RDWR | os.O_NONBLOCK | os.O_CLOEXEC)
        self._notify = os.open(self._notify_path, os.O_RDWR | os.O_NONBLOCK | os.O_CLOEXEC)
        self.escape_timeout_s = escape_timeout_s
        self.handshake_timeout_s = handshake_timeout_s
        self._vnow = 0
        self._hub: Any = None  # HubQuiet, or the InProcessHub itself (settled_busy())
        #: The hub's pump when it runs in this process (hilbench.vcan.inproc): the clock
        #: turns it wherever it waits on the hub.
        self._pump: Callable[[], int] | None = None
        self._waits_on: list[Any] = []  # what _wait_notify sleeps on (the FIFO, the hub)
        self.spin = Spin()  # spin-waits, or sleeps while the machine is contended
        self._drains: list[tuple[Callable[[], int], int | None]] = []
        self._listened: set[int] = set()  # ids of the buses `listen` drains
        self._drain_poll = select.poll()
        self._drain_fds = 0
        self._kept_buses: list[Any] = []  # buses whose frames the in-process hub keeps
        self._kept_count: Callable[[], int] = lambda: 0
        self._wake_unread = False  # a wake byte was written that the DUT may not have read
        self._serial: tuple[int, Callable[[], int]] | None = None
        self._dut: subprocess.Popen[bytes] | None = None
        # What the last quiescent point saw; equal again means nothing can be in flight.
        self._quiet_mark: tuple[int, int, int] | None = None
        self.sent = 0  # CAN frames the bench sent (counted by count_sends)
        self._started = False  # t = 0 has been reached (start() returned)
        self._settling = False  # inside settle(): a frame a drain's handler sends goes at once
        self._steps: dict[str, int] = defaultdict(int)
        self.figures: dict[str, float] = defaultdict(float)
        #: wall seconds spent in each node's steps (a step ends where the next thing starts)
        self.node_s: dict[str, float] = defaultdict(float)
        self._span: tuple[str, float] | None = None
        self._final: dict[str, Any] | None = None  # describe() as it was at close()
        #: Set when quiescence never came mid-run: from then on time runs free (no waits)
        #: and the run fails with LOCKSTEP_ESCAPE instead of hanging.
        self.stuck: str | None = None

    # ---- wiring (before t = 0) ----

    def child_env(self, env: Mapping[str, str], serial_path: str | None = None) -> dict[str, str]:
        """The DUT's environment: libhiltime.so preloaded, pointed at this run's page."""
        out = dict(env)
        lib = str(library_path())
        others = [p for p in out.get("LD_PRELOAD", "").replace(":", " ").split() if p != lib]
        # First, so its recvmsg/ioctl see (and re-date) what libhilvcan.so returns.
        out["LD_PRELOAD"] = " ".join([lib, *others])
        out["HILTIME_PAGE"] = str(self.page.path)
        out["HILTIME_WAKE"] = str(self._wake_path)
        out["HILTIME_NOTIFY"] = str(self._notify_path)
        if serial_path is not None:
            out["HILTIME_SERIAL_RDEV"] = str(os.stat(serial_path).st_rdev)
        return out

    def dut_env(self, env: Mapping[str, str], serial_path: str | None = None) -> dict[str, str]:
        """The DUT runs with the time preload (see `child_env`)."""
        return self.child_env(env, serial_path=serial_path)

    def steps_devices(self) -> bool:
        """A simulated device runs only when its node steps it: on virtual time."""
        return True

    def listen(self, bus: Any, handlers: Sequence[Any]) -> Listening:
        """No listener thread: the bus is drained in the stepping thread at each settle, and
        a frame's time is the virtual now (the same stamps on every run)."""
        calls = list(handlers)
        keep = getattr(bus, "keep_received", None)
        if keep is not None and keep():
            # The hub in this process keeps the bus's frames: taking them is one call a
            # settle, no poll() and no receive system call a frame; and none at all when
            # the hub says it keeps nothing for any bus.
            self._kept_buses.append(bus)
            self._kept_count = bus.kept_by.kept
            self.add_drain(lambda: drain_kept(bus, self, calls), KEPT)
        else:
            self.add_drain(lambda: drain_on_virtual_time(bus, self, calls), bus.fileno())
        self._listened.add(id(bus))
        return Listening(lambda: None)

    def listens_to(self, bus: Any) -> bool:
        """Whether `listen` already drains this bus."""
        return id(bus) in self._listened

    def settles_after(self, node: str) -> bool:
        """After each node that feeds the DUT (SETTLE_AFTER)."""
        return node in SETTLE_AFTER

    def adopt_dut(self, proc: subprocess.Popen[bytes]) -> None:
        """Watch this process: time waits for it until it blocks or exits."""
        self._dut = proc

    def attach_hub(self, directory: Path, local: Any = None) -> None:
        """Count the userspace CAN hub of `directory` in quiescence. `local`: that hub runs
        in this process (an InProcessHub), and the clock turns it."""
        if local is None:
            self._hub = HubQuiet(directory, self.spin)
            return
        self._hub, self._pump = local, local.pump
        self._waits_on = [self._notify, local]

    def attach_serial(self, slave_fd: int, written: Callable[[], int]) -> None:
        """Count the DUT's serial port in quiescence: `written()` bytes sent to the pty so far."""
        self._serial = (slave_fd, written)

    def count_sends(self, can_bus: Any) -> None:
        """Count the frames sent on this bench bus, so a settle with nothing new is free;
        and let the DUT take each frame before the next one goes out (`before_input`)."""
        send = can_bus.send
        if getattr(can_bus, "routes_in_process", False):
            def counted(msg: Any, timeout: float | None = None) -> None:
                self.before_input()
                self.sent += 1
                send(msg, timeout)  # routed as it returns: the DUT wakes to it now
        else:
            def counted(msg: Any, timeout: float | None = None) -> None:
                self.before_input()
                self.sent += 1
                send(msg, timeout)
                if self._pump is not None:
                    self._pump()  # route it now: the DUT wakes to it while the step goes on

        can_bus.send = counted

    def before_input(self) -> None:
        """One input at a time: settle if a frame or a serial byte went out since the last
        quiescent point (free otherwise)."""
        # A step that sends two frames (a duplicated or a held-back frame and the new one,
        # a babbling node's burst) raced the DUT: the hub routes the first at once, and
        # whether the DUT's answer to it went on the bus before or after the second frame
        # depended on how fast each process ran (can.log differed from run to run). So a
        # bench frame (or serial write) waits until the DUT has taken the one before it,
        # as each sender's input already does (SETTLE_AFTER).
        mark = self._quiet_mark
        if not self._started or self._settling or (
                mark is not None and mark[1] == self.sent
                and (self._serial is None or mark[2] == self._serial[1]())):
            return  # nothing sent since the last quiescent point (or a drain's handler)
        span = self._span
        self.settle()
        self.figures["frame_settles"] += 1
        if span is not None:  # the rest of the step is still the node's
            self._span = (span[0], time.perf_counter())

    def add_drain(self, drain: Callable[[], int], fileno: int | None = None) -> None:
        """A bench-side receive hook (returns how much it took), run in order at each settle;
        with `fileno`, only when that socket is readable (one poll() for all of them)."""
        self._drains.append((drain, fileno))
        if fileno is not None and fileno != KEPT:
            self._drain_poll.register(fileno, select.POLLIN)
            self._drain_fds += 1

    def _drain(self) -> int:
        t0 = time.perf_counter()
        ready = {fd for fd, _ev in self._drain_poll.poll(0)} if self._drain_fds else set()
        if self._kept_buses and (self._kept_count() or any(
                b.holds_taken for b in self._kept_buses)):
            ready.add(KEPT)
        # Registration order, whatever poll() returned: the same order on every run.
        taken = sum([d() for d, fd in self._drains if fd is None or fd in ready])
        self.figures["drain_s"] += time.perf_counter() - t0
        return taken

    # ---- the clock interface ----

    def start(self) -> None:
        """t = 0: wait for the DUT to attach and block for the first time."""
        if self._dut is not None:
            deadline = time.monotonic() + self.handshake_timeout_s
            while self.page.dut().state in (pg.STATE_NONE, pg.STATE_RUNNING):
                if self._dut.poll() is not None:
                    break  # exited before t = 0: the run's DUT_EXITED verdict says so
                if time.monotonic() > deadline:
                    view = self.page.dut()
                    what = ("never attached to the time page: a static binary, or LD_PRELOAD "
                            "dropped" if view.state == pg.STATE_NONE else
                            "attached but never blocked in an interposed wait")
                    raise LockstepError(
                        f"the DUT {what} within {self.handshake_timeout_s:g} s; it cannot run in "
                        "lockstep (use --clock realtime)")
                self._wait_notify(0.01)
        self.settle()
        self._started = True

    def now(self) -> float:
        """Virtual sim time in seconds."""
        return self._vnow / NS

    def wait_until(self, t: float) -> None:
        """Advance virtual time to `t`, stopping at every earlier DUT deadline on the way."""
        self._end_span()
        target = round(t * NS)
        # The caller settled after its last step that fed the DUT (the runner does).
        while self.stuck is None:
            # One reading of the page decides: a thread of a multi-threaded DUT can wake
            # after the last settle (a wake byte another thread took still ends its wait),
            # and its deadline is unknown until it blocks again -- read twice, "blocked"
            # then "running: no deadline", and time would jump past it.
            live = self._dut is not None and self._dut.poll() is None
            view = self.page.dut() if live else None
            if view is not None and view.state == pg.STATE_RUNNING:
                self.settle()
                continue
            deadline = (view.deadline_ns if view is not None and view.state == pg.STATE_BLOCKED
                        else pg.NO_DEADLINE)
            if deadline > target:
                break
            self._advance(max(deadline, self._vnow))
            self._wake_dut()
            self.settle()
        self._advance(max(target, self._vnow))

    def wall_to_sim(self, monotonic_s: float) -> float:
        """Wall readings mean nothing on virtual time: the current sim time."""
        del monotonic_s
        return self.now()

    @property
    def epoch_at_zero(self) -> float:
        """The fixed virtual date of t = 0."""
        return float(VIRTUAL_EPOCH_S)

    def epoch_to_sim(self, epoch_s: float) -> float:
        """Convert a virtual-epoch stamp (frames the bench stamped itself) to sim time."""
        return epoch_s - VIRTUAL_EPOCH_S

    def stamp(self) -> float:
        """The epoch-based timestamp of now, for frames received in lockstep."""
        return VIRTUAL_EPOCH_S + self._vnow / NS

    def note_step(self, node: str, t: float) -> None:
        """Steps start exactly on schedule in lockstep; counted and timed (wall)."""
        del t
        now = time.perf_counter()
        span = self._span
        if span is not None:
            self.node_s[span[0]] += now - span[1]
        self._steps[node] += 1
        self._span = (node, now)

    def _end_span(self) -> None:
        if self._span is not None:
            node, t0 = self._span
            self.node_s[node] += time.perf_counter() - t0
            self._span = None

    def lateness(self) -> dict[str, LatenessStats]:
        """All zero: a lockstep step is never late (the figures stay comparable)."""
        return {n: LatenessStats(0.0, 0.0, 0.0, k) for n, k in self._steps.items()}

    # ---- quiescence ----

    def settle(self) -> None:
        """Return once nothing is in flight and the DUT is blocked (or gone)."""
        self._settling = True
        try:
            self._settle()
        finally:
            self._settling = False

    def _settle(self) -> None:
        self._end_span()
        if self.stuck is not None:
            return
        mark = self._mark()
        if self._quiet_mark is not None and self._quiet_mark == mark:
            self.figures["settles_free"] += 1
            return
        t0 = time.perf_counter()
        self.figures["settles"] += 1
        if self._quiet_mark is not None and self._quiet_mark[0] == mark[0]:
            # Input went out to a blocked DUT: it is about to wake. Asking the hub now would
            # only hear "in flight"; a moment's yield usually sees the DUT running instead.
            self._await_wake(mark[0])
        last_progress = time.monotonic()
        while True:
            why = self._busy()
            if why is None:
                # The hub has routed all it could read and the DUT is blocked: what the hub
                # queued to the bench's own sockets is all there is, and is taken now.
                self._drain()
                break
            # Meanwhile keep the bench's sockets from filling up while a slow DUT reacts.
            if self._drain():
                last_progress = time.monotonic()
            if why == "dut":
                self._wait_notify(0.05)
            elif why == "serial":
                time.sleep(0)  # the tty layer moves bytes on a kernel worker; let it run
            if time.monotonic() - last_progress > self.escape_timeout_s:
                self.stuck = self._stuck_message(why)
                return
        self.figures["settle_s"] += time.perf_counter() - t0
        self._quiet_mark = self._mark()
        # Old "blocked" notes would end the next settle's wait for a wake at once.
        with contextlib.suppress(BlockingIOError):
            os.read(self._notify, 4096)

    def _await_wake(self, seq: int) -> None:
        # Input went out to a blocked DUT: spin (yielding the core to the DUT and the hub)
        # until the preload says it blocked again, or WAKE_WAIT_S passes. Sleeping on the
        # notify FIFO instead costs a vCPU wake-up (~40 us on a VM) per feed -- except on a
        # contended machine (spin.py), where the settle goes straight to that sleep.
        t0 = time.perf_counter()
        end = t0 + WAKE_WAIT_S
        page, spin = self.page, self.spin
        while (now := page.seq()) == seq or now % 2 or page.state() == pg.STATE_RUNNING:
            if time.perf_counter() > end or not (spin.hot() and spin.yield_core()):
                self.figures["wake_missed"] += 1
                break
        self.figures["wake_wait_s"] += time.perf_counter() - t0

    def _mark(self) -> tuple[int, int, int]:
        """(DUT state changes, bench CAN frames sent, serial bytes written) so far."""
        written = self._serial[1]() if self._serial is not None else 0
        return self.page.seq(), self.sent, written

    def _busy(self) -> str | None:
        """What keeps the run from being quiescent right now, or None."""
        if self._pump is not None:
            self._pump()  # first: a DUT waiting for the hub's reply runs on once it is sent
        page = self.page
        seq = page.seq()
        view = page.dut()
        dut = self._dut
        # The page says "exited" when the preload's exit hook ran; a DUT killed by a signal
        # says nothing, so ask the process itself wherever the page's word is not enough.
        if dut is not None and view.state != pg.STATE_EXITED and (
                view.state != pg.STATE_BLOCKED or view.seq != seq or self._wake_waiting()
        ) and dut.poll() is None:
            return "dut"
        if self._serial is not None and (view.state != pg.STATE_BLOCKED or view.watch_serial):
            # Bytes the DUT has not read are in flight while its wait watches the port (they
            # will wake it, maybe after the tty layer's worker moves them); a wait that does
            # not watch the port leaves them for later, which is quiescent.
            _fd, written = self._serial
            if written() > view.serial_rx and dut is not None and dut.poll() is None:
                return "serial"
        if self._hub is not None:
            t0 = time.perf_counter()
            busy = self._hub.settled_busy()
            self.figures["hub_asks"] += 1
            self.figures["hub_s"] += time.perf_counter() - t0
            if busy:
                return "hub"
        if dut is not None and page.seq() != seq and dut.poll() is None:
            return "dut"
        return None

    def _wake_waiting(self) -> bool:
        """A wake byte is still unread (only asked of the FIFO after a wake was written)."""
        if not self._wake_unread:
            return False
        self._wake_unread = _fifo_bytes(self._wake) > 0
        return self._wake_unread

    def _wait_notify(self, timeout: float) -> None:
        """Sleep until the preload says it blocked (or `timeout`), then drain its notes."""
        t0 = time.perf_counter()
        ready, _, _ = select.select(self._waits_on or [self._notify], [], [], timeout)
        if self._pump is not None:
            self._pump()  # the DUT may be waiting for the hub (its start-up binds)
        if self._notify in ready:
            with contextlib.suppress(BlockingIOError):
                os.read(self._notify, 4096)
        self.figures["dut_wait_s"] += time.perf_counter() - t0

    def _advance(self, ns: int) -> None:
        self._vnow = ns
        self.page.set_vnow(ns)

    def _wake_dut(self) -> None:
        self.figures["dut_wakes"] += 1
        self._quiet_mark = None
        self._wake_unread = True
        os.write(self._wake, b"w")

    def _stuck_message(self, why: str) -> str:
        view = self.page.dut()
        if why == "dut":
            state = pg.STATE_NAMES.get(view.state, view.state)
            return (f"the DUT has not blocked in an interposed wait for "
                    f"{self.escape_timeout_s:g} s of wall time (state {state}): it "
                    "escapes lockstep (a raw syscall, a blocking read, a busy loop or a vDSO "
                    "clock); run it with --clock realtime")
        if why == "serial":
            return "serial bytes to the DUT stayed in flight (the DUT stopped reading its port)"
        return "CAN frames stayed queued in the userspace hub (a reader stopped reading)"

    def escapes(self) -> tuple[int, str]:
        """How many escapes the preload saw, and the first in words."""
        d = self.describe()
        return d["escapes"], d["escape_note"]

    def describe(self) -> dict[str, Any]:
        """Figures for results.json: where the wall time of the run's settles went."""
        if self._final is not None:
            return self._final
        view = self.page.dut()
        escapes, note = view.escapes, self.page.note()
        if self.stuck is not None:
            escapes, note = escapes + 1, f"{self.stuck}; {note}" if note else self.stuck
        return {**{k: round(v, 6) for k, v in self.figures.items()}, "dut_waits": view.waits,
                "spin_gave_way": self.spin.gave_way,
                "node_s": {k: round(v, 6) for k, v in self.node_s.items()},
                "escapes": escapes, "escape_note": note}

    def close(self) -> None:
        """Release the page, the FIFOs and the hub connection (figures stay readable)."""
        if self._final is not None:
            return
        self._final = self.describe()
        if self._hub is not None and self._pump is None:  # a local hub is the namespace's
            self._hub.close()
        self._hub = self._pump = None
        self._waits_on = []
        for fd in (self._wake, self._notify):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.page.close()


def _fifo_bytes(fd: int) -> int:
    """Bytes readable on `fd` (FIONREAD), without reading them."""
    buf = bytearray(4)
    fcntl.ioctl(fd, termios.FIONREAD, buf)
    return int.from_bytes(buf, "little")


#: The "descriptor" of a drain of kept frames (listen): due when the hub keeps any.
KEPT = -1

#: Frames one drain takes at most: a DUT that floods the bus without ever blocking would
#: otherwise keep the drain (and the run) in one instant for ever.
DRAIN_MAX = 20_000


def drain_kept(can_bus: Any, clock: LockstepClock, handlers: Sequence[Any]) -> int:
    """`drain_on_virtual_time` for a bus whose frames the in-process hub keeps for it."""
    msgs = can_bus.take_received(DRAIN_MAX)
    if not msgs:
        return 0
    calls = [getattr(h, "on_message_received", h) for h in handlers]
    stamp = clock.stamp()  # handlers never move time: one instant for the whole drain
    for msg in msgs:
        msg.timestamp = stamp
        for call in calls:
            call(msg)
    return len(msgs)


def drain_on_virtual_time(can_bus: Any, clock: LockstepClock, handlers: Sequence[Any]) -> int:
    """Hand every queued frame to `handlers`, stamped with the virtual now."""
    # The userspace CAN's bus takes a frame without BusABC.recv's timing loop.
    recv = getattr(can_bus, "recv_nowait", None) or (lambda: can_bus.recv(timeout=0))
    calls = [getattr(h, "on_message_received", h) for h in handlers]
    n = 0
    stamp = clock.stamp()  # handlers never move time: one instant for the whole drain
    while n < DRAIN_MAX and (msg := recv()) is not None:
        msg.timestamp = stamp
        for call in calls:
            call(msg)
        n += 1
    return n
