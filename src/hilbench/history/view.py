"""What the history says per case: verdicts and metrics over the nights, changes, flakiness.

A case *changed* when its verdict on one night differs from its last judged verdict
before, and the two runs were not of the same build in real time (that is flakiness,
`hilbench.compare.flaky`: listed per build with how often it failed, never as a change).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hilbench.campaign.summary import FAIL, PASS
from hilbench.compare.flaky import REALTIME, Tally, tally
from hilbench.compare.sides import CaseKey
from hilbench.history.store import Entry, HistoryDB, RunRow


@dataclass
class Change:
    """A verdict that changed from one entry to a later one of the same case."""

    before: Entry
    after: Entry
    cls_before: str
    cls_after: str
    build_before: str
    build_after: str
    failed: tuple[str, ...]  # the failed verdicts after the change (when it failed)
    reproduce: str | None


@dataclass
class CaseHistory:
    """One case over the entries that ran it."""

    key: CaseKey
    suite: str
    points: list[tuple[Entry, RunRow]] = field(default_factory=list)  # in time order
    changes: list[Change] = field(default_factory=list)
    flaky: dict[str, Tally] = field(default_factory=dict)  # build name -> its real-time tally

    @property
    def is_flaky(self) -> bool:
        return any(t.flaky for t in self.flaky.values())

    @property
    def last(self) -> str:
        return self.points[-1][1].cls if self.points else ""


@dataclass
class HistoryView:
    """Everything the history page draws."""

    entries: list[Entry]
    cases: list[CaseHistory]
    builds: dict[int, tuple[str, str, str | None]]
    total_entries: int

    @property
    def changed(self) -> list[CaseHistory]:
        return [c for c in self.cases if c.changes]

    @property
    def flaky(self) -> list[CaseHistory]:
        return [c for c in self.cases if c.is_flaky]


def _judged_cls(rows: list[RunRow]) -> str | None:
    """One entry's verdict on a case (a campaign may run a case twice): fail if any failed."""
    classes = {r.cls for r in rows}
    if FAIL in classes:
        return FAIL
    return PASS if PASS in classes else None


def load_view(db: HistoryDB, suite: str | None = None, last: int | None = None,
              case_filter: str | None = None) -> HistoryView:
    """Read the entries (of `suite`, the last N) and build every case's history."""
    entries = db.entries(suite, last)
    by_id = {e.id: e for e in entries}
    builds = db.builds()
    grouped: dict[CaseKey, dict[int, list[RunRow]]] = {}
    for row in db.runs(list(by_id)):
        if case_filter and case_filter not in row.case.label():
            continue
        grouped.setdefault(row.case, {}).setdefault(row.entry_id, []).append(row)
    order = {e.id: i for i, e in enumerate(entries)}
    cases = []
    for key, per_entry in grouped.items():
        ids = sorted(per_entry, key=order.__getitem__)
        ch = CaseHistory(key, by_id[ids[0]].suite)
        per_build: dict[str, list[tuple[str, str]]] = {}
        for eid in ids:
            for row in per_entry[eid]:
                ch.points.append((by_id[eid], row))
                name = builds.get(row.build_id, ("none", "", None))[0]
                per_build.setdefault(name, []).append((row.clock, row.cls))
        ch.flaky = {b: tally(obs) for b, obs in per_build.items() if tally(obs).runs}
        flaky_builds = {b for b, t in ch.flaky.items() if t.flaky}
        prev: tuple[Entry, str, RunRow] | None = None
        for eid in ids:
            rows = per_entry[eid]
            cls = _judged_cls(rows)
            if cls is None:
                continue
            row = next((r for r in rows if r.cls == cls), rows[0])
            if prev is not None and prev[1] != cls:
                b0 = builds.get(prev[2].build_id, ("none", "", None))[0]
                b1 = builds.get(row.build_id, ("none", "", None))[0]
                same_realtime = (prev[2].build_id == row.build_id and row.clock == REALTIME
                                 and prev[2].clock == REALTIME)
                # A flaky build's verdict is no evidence of a change, either side of it.
                if not (same_realtime or b0 in flaky_builds or b1 in flaky_builds):
                    ch.changes.append(Change(prev[0], by_id[eid], prev[1], cls, b0, b1,
                                             row.failed, row.reproduce))
            prev = (by_id[eid], cls, row)
        cases.append(ch)
    cases.sort(key=lambda c: (not c.changes, not c.is_flaky, c.suite, c.key))
    return HistoryView(entries, cases, builds, len(db.entries(suite)))
