"""Spin-waits that give way to sleeping while the machine is contended.

Alone on this 2-vCPU machine a lockstep run is fastest when the bench and the hub spin
(yielding the core) instead of sleeping: waking a sleeping vCPU costs ~40 us, most of
a settle. With a second run beside it, the same spinning is the worst choice: a yield
then hands the other run's bench a whole time slice, and a busy-looking core is never
given the DUT that is waiting for one (two maze runs side by side took 4.7-5.4 s each
spinning, 2.2 s each sleeping, against 1.4 s for one alone). A yield that comes back
late is the sign: from then on the waits sleep for a while before trying again.
"""

from __future__ import annotations

import os
import time

#: A yield that returns later than this gave the core to someone who needed it (on an
#: idle machine it returns in ~1 us, or ~10 us when the DUT ran meanwhile).
CONTENDED_YIELD_S = 0.0002
#: How long the waits then sleep instead of spinning before they try again.
COLD_S = 0.02


class Spin:
    """One run's spin policy, shared by its waits (the clock's and the hub asks')."""

    def __init__(self) -> None:
        self._cold_until = 0.0
        #: Times a yield came back late and the waits went to sleeping.
        self.gave_way = 0

    def hot(self) -> bool:
        """True when spinning is worth it (no contention seen lately)."""
        return time.perf_counter() >= self._cold_until

    def yield_core(self) -> bool:
        """Yield the core once; False when that showed contention (stop spinning then)."""
        t0 = time.perf_counter()
        os.sched_yield()
        t1 = time.perf_counter()
        if t1 - t0 < CONTENDED_YIELD_S:
            return True
        self._cold_until = t1 + COLD_S
        self.gave_way += 1
        return False
