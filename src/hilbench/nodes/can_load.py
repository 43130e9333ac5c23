"""What the CAN monitor takes from a bus that may be flooded: a frame budget, and the
babble check.

A virtual bus has no bit rate: a babbling DUT can put 10^5 frames a second on it, more
than the bench's Python can decode, publish and log. The monitor therefore records at most
`RECORD_FPS` frames a second (what a 500 kbit/s bus carries), counts the rest by id
and says so, and its verdict names a DUT that sent more than `BABBLE_FPS` frames a second
on ids the bench does not send itself.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Iterable, Mapping
from typing import Any

from hilbench.oracles import Verdict

#: Frames a 500 kbit/s bus carries at most each second (8-byte standard frames, stuffed).
BUS_FPS = 4_500
#: Frames per second the monitor decodes, publishes and logs; beyond it they are counted only.
RECORD_FPS = BUS_FPS
#: A DUT that sends more than this many frames in one second (on ids the bench does not
#: send) is babbling: the reference sends ~60 a second.
BABBLE_FPS = 1_000
#: The ids the bench's own nodes send (DBC senders JOYSTICK and POWER_MODULE).
BENCH_IDS = frozenset({0x101, 0x111})


class FrameBudget:
    """Counts every frame by id and second; `admit()` says whether to record it."""

    def __init__(self, bench_ids: Iterable[int] = BENCH_IDS) -> None:
        self.bench_ids = frozenset(bench_ids)
        self.seen = 0
        self.dropped = 0
        self.by_id: collections.Counter[int] = collections.Counter()
        self.foreign_per_second: collections.Counter[int] = collections.Counter()
        self._second = -math.inf
        self._recorded_this_second = 0

    def admit(self, arbitration_id: int, stamp: float, is_error: bool = False) -> bool:
        """Count one frame received at `stamp` (seconds); True if it should be recorded."""
        self.seen += 1
        if not is_error:
            self.by_id[arbitration_id] += 1
            if arbitration_id not in self.bench_ids:
                self.foreign_per_second[int(stamp)] += 1
        second = int(stamp)
        if second != self._second:
            self._second, self._recorded_this_second = second, 0
        if self._recorded_this_second >= RECORD_FPS:
            self.dropped += 1
            return False
        self._recorded_this_second += 1
        return True

    def figures(self) -> dict[str, Any]:
        top = self.by_id.most_common(5)
        return {"frames_seen": self.seen, "frames_not_recorded": self.dropped,
                "record_fps": RECORD_FPS,
                "peak_foreign_fps": max(self.foreign_per_second.values(), default=0),
                "top_ids": {f"0x{i:03X}": n for i, n in top}}

    def babble_verdict(self, faults: Iterable[Mapping[str, Any]] = ()) -> Verdict | None:
        """A failing `can_babble` verdict when the DUT flooded the bus; None otherwise.
        Ids of the bench's own can_babble faults are the bench's, not the DUT's."""
        injected = {int(f.get("id", 0)) for f in faults if f.get("kind") == "can_babble"}
        per_second = self.foreign_per_second
        if injected:  # the per-second figures include the injected ids: count them out
            per_second = collections.Counter()
            share = sum(n for i, n in self.by_id.items() if i not in self.bench_ids
                        and i not in injected)
            total = sum(n for i, n in self.by_id.items() if i not in self.bench_ids)
            if total:
                for s, n in self.foreign_per_second.items():
                    per_second[s] = round(n * share / total)
        peak = max(per_second.values(), default=0)
        if peak <= BABBLE_FPS:
            return None
        ids = [(i, n) for i, n in self.by_id.most_common()
               if i not in self.bench_ids and i not in injected][:3]
        named = ", ".join(f"0x{i:03X} x{n}" for i, n in ids)
        return Verdict("can_babble", False,
                       f"DUT_CAN_BABBLE: up to {peak} frames a second from the DUT (over "
                       f"{BABBLE_FPS}; a 500 kbit/s bus carries ~{BUS_FPS}); most on {named}; "
                       f"{self.dropped} frames beyond {RECORD_FPS}/s were counted, not "
                       "recorded", {"peak_fps": peak, "top_ids": dict(ids),
                                    "not_recorded": self.dropped})
