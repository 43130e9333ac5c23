"""`--pace X`: virtual time held to at most X times the wall clock, so a person can watch.

Only the stepping loop waits: virtual time, and so every recording, is the same as an
unpaced run's. X = 1 is real time.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class Pace:
    """Sleeps before sim time `t` until the wall clock has run `t / factor` seconds."""

    def __init__(self, factor: float) -> None:
        if not factor > 0:
            raise ValueError(f"pace factor must be > 0, got {factor!r}")
        self.factor = factor
        self._wall0: float | None = None
        self.slept_s = 0.0

    def wait(self, t: float) -> None:
        """Return once sim time `t` is no further ahead of the wall clock than allowed."""
        now = time.monotonic()
        if self._wall0 is None:
            self._wall0 = now - t / self.factor
        delay = self._wall0 + t / self.factor - now
        if delay > 0:
            time.sleep(delay)
            self.slept_s += delay


def paced(wait_until: Callable[[float], None], pace: Pace | None) -> Callable[[float], None]:
    """`wait_until` that first waits for `pace` (or `wait_until` itself without one)."""
    if pace is None:
        return wait_until

    def wait(t: float) -> None:
        pace.wait(t)
        wait_until(t)

    return wait
