"""The run's clock (docs/design.md#time): one per run, owned by the runner.

Nodes never read the wall clock for simulation purposes; they get `t` from
the runner. Real-time mode paces sim time to the wall clock and measures how
late each node's step started. The runner only ever asks the clock to
`wait_until(t)`, so a lockstep clock can later replace the pacing without
touching the nodes.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np


@dataclass
class LatenessStats:
    """How late a node's steps started against the schedule, in milliseconds."""

    p50_ms: float
    p99_ms: float
    max_ms: float
    steps: int


class RealTimeClock:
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
