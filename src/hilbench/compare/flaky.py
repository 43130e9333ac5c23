"""Flaky or broken: what repeated runs of one build say about a case.

A case is flaky for a build when real-time runs of that build on that case (same
scenario, seed, driver and fault) do not all get the same verdict: the bench's timing,
not the build, decided. Lockstep runs are exact (bit-identical recordings), so a
lockstep flip is never flaky: it is the build, or the plan, that changed. Runs that
fell behind real time (TIMING_DEGRADED) or crashed the bench are evidence neither way.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from hilbench.campaign.summary import FAIL, PASS, TIMING

REALTIME = "realtime"


@dataclass(frozen=True)
class Tally:
    """Real-time verdicts of one build on one case: how many runs, how many failed."""

    runs: int = 0
    failed: int = 0

    @property
    def flaky(self) -> bool:
        return 0 < self.failed < self.runs

    def __add__(self, other: Tally) -> Tally:
        return Tally(self.runs + other.runs, self.failed + other.failed)

    def text(self) -> str:
        return f"failed {self.failed} of {self.runs} real-time runs"


def tally(observations: Iterable[tuple[str, str]]) -> Tally:
    """Count (clock, class) observations: only judged real-time runs count.

    A timing-degraded run's controller verdicts all passed (else it would be `fail`),
    but its figures are not to be trusted, so it is left out like a crash.
    """
    runs = failed = 0
    for clock, cls in observations:
        if clock != REALTIME or cls == TIMING or cls not in (PASS, FAIL):
            continue
        runs += 1
        failed += cls == FAIL
    return Tally(runs, failed)
