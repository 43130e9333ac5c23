"""The run's clock (docs/design.md#time): one per run, owned by the runner, one interface.

Nodes never read the wall clock for simulation purposes; they get `t` from
the runner and ask the clock for what else they need. Like python-can's
`BusABC`, `Clock` is the one interface: the hooks a node calls (`listen`,
`dut_env`, `adopt_dut`) and the runner calls (`settles_after`, `settle`,
`describe`) have real-time defaults here, and `LockstepClock`
(hilbench.lockstep) overrides them. No node ever asks which clock it runs on.
"""

from __future__ import annotations

import subprocess
import time
from abc import ABC, abstractmethod
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import can
import numpy as np

#: How often a real-time listener thread wakes to see whether it was stopped (s).
LISTENER_POLL_S = 0.05


@dataclass
class LatenessStats:
    """How late a node's steps started against the schedule, in milliseconds."""

    p50_ms: float
    p99_ms: float
    max_ms: float
    steps: int


class Listening:
    """Frames of one bench CAN bus reaching their handlers until `stop()` (idempotent)."""

    def __init__(self, stop: Callable[[], None]) -> None:
        self._stop: Callable[[], None] | None = stop

    def stop(self) -> None:
        """No handler is called after this returns."""
        stop, self._stop = self._stop, None
        if stop is not None:
            stop()


class Clock(ABC):
    """A run's time, and what nodes and the runner may ask of it."""

    #: Recorded in results.json ("realtime" or "lockstep"); never a node's business.
    mode: ClassVar[str]

    @abstractmethod
    def start(self) -> None:
        """Set sim time 0 to now."""

    @abstractmethod
    def now(self) -> float:
        """Sim time in seconds."""

    @abstractmethod
    def wait_until(self, t: float) -> None:
        """Block until sim time `t` (returns at once when already past it)."""

    @abstractmethod
    def wall_to_sim(self, monotonic_s: float) -> float:
        """Convert a `time.monotonic()` reading to sim time."""

    @property
    @abstractmethod
    def epoch_at_zero(self) -> float:
        """The wall-clock (epoch) time of sim t = 0, to give recordings real dates."""

    @abstractmethod
    def epoch_to_sim(self, epoch_s: float) -> float:
        """Convert a `time.time()`-based stamp (SocketCAN's SO_TIMESTAMP) to sim time."""

    @abstractmethod
    def note_step(self, node: str, t: float) -> None:
        """A node starts its step scheduled at sim time `t`."""

    @abstractmethod
    def lateness(self) -> dict[str, LatenessStats]:
        """Per-node lateness figures for results.json."""

    # ---- hooks for nodes ----

    def listen(self, bus: can.BusABC, handlers: Sequence[Any]) -> Listening:
        """Hand every frame `bus` receives to `handlers` (python-can listeners or callables).

        Real time: a listener thread, frames stamped by the socket as they arrive.
        """
        notifier = can.Notifier(bus, list(handlers), timeout=LISTENER_POLL_S)
        return Listening(notifier.stop)

    def dut_env(self, env: Mapping[str, str], serial_path: str | None = None) -> dict[str, str]:
        """The DUT's environment on this clock (real time: unchanged)."""
        return dict(env)

    def adopt_dut(self, proc: subprocess.Popen[bytes]) -> None:  # noqa: B027 (a hook)
        """The DUT process has started (real time: nothing to do)."""

    def steps_devices(self) -> bool:
        """Whether a simulated device (the AVR of `--ultrasonic simavr`) is stepped by its
        node on sim time (lockstep) rather than keeping pace with the wall clock on its own
        (real time: False)."""
        return False

    # ---- hooks for the runner ----

    def settles_after(self, node: str) -> bool:
        """Whether the runner calls `settle()` after `node`'s step (real time: never)."""
        return False

    def settle(self) -> None:  # noqa: B027 (a hook)
        """Wait until what the last step sent has been taken (real time: nothing)."""

    def before_input(self) -> None:  # noqa: B027 (a hook)
        """A node is about to put more input on its way to the DUT in the same step: wait
        until the DUT has taken what went before (real time: nothing; CAN sends do it
        themselves)."""

    def describe(self) -> dict[str, Any] | None:
        """This clock's own figures for results.json (real time: none)."""
        return None


class RealTimeClock(Clock):
    """Sim time paced to the wall clock."""

    mode = "realtime"

    def __init__(self) -> None:
        self._wall0 = time.monotonic()
        self._epoch0 = time.time()
        self._lateness: dict[str, list[float]] = defaultdict(list)

    def start(self) -> None:
        """Set sim time 0 to now."""
        self._wall0 = time.monotonic()
        self._epoch0 = time.time()

    def now(self) -> float:
        """Sim time in seconds."""
        return time.monotonic() - self._wall0

    def wait_until(self, t: float) -> None:
        """Block until sim time `t` (returns at once when already past it)."""
        delay = self._wall0 + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    def wall_to_sim(self, monotonic_s: float) -> float:
        """Convert a `time.monotonic()` reading (e.g. a frame timestamp) to sim time."""
        return monotonic_s - self._wall0

    @property
    def epoch_at_zero(self) -> float:
        """The wall-clock (epoch) time of sim t = 0, to give recordings real dates."""
        return self._epoch0

    def epoch_to_sim(self, epoch_s: float) -> float:
        """Convert a `time.time()`-based stamp (SocketCAN's SO_TIMESTAMP) to sim time."""
        return epoch_s - self._epoch0

    def note_step(self, node: str, t: float) -> None:
        """Record how late `node` starts its step scheduled at sim time `t`."""
        self._lateness[node].append(max(0.0, self.now() - t))

    def lateness(self) -> dict[str, LatenessStats]:
        """Per-node lateness figures for results.json."""
        out = {}
        for node, values in self._lateness.items():
            a = np.asarray(values) * 1e3
            out[node] = LatenessStats(
                p50_ms=float(np.percentile(a, 50)),
                p99_ms=float(np.percentile(a, 99)),
                max_ms=float(a.max()),
                steps=len(a),
            )
        return out
