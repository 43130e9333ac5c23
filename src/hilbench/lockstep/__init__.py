"""Lockstep: the unmodified DUT on the bench's virtual time.

`libhiltime.so` (hiltime.c) puts the DUT's clocks and waits on a shared time
page; `LockstepClock` owns that page, advances virtual time only when every
party is quiescent, and has the `RealTimeClock` interface so the runner and
the nodes need no other change. See README.md.
"""

from hilbench.lockstep.clock import LockstepClock, LockstepError

__all__ = ["LockstepClock", "LockstepError"]
