"""The history database: every night's results, one SQLite file.

One *entry* per folder added (a `hilbench run --out` folder or a campaign folder: a
night of one suite), with the build that ran it (name, binary hash, options) and the
time. One row per run keeps what the history page and the flakiness check need -- the
case, the class (pass / fail / timing / crashed), the compared metrics, the failed
verdicts' names and, for failures, the command that reproduces it -- not the whole
record, so a year of nightly campaigns stays tens of megabytes.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from hilbench.campaign.summary import CRASHED, FAIL, PASS, TIMING
from hilbench.compare.metrics import METRIC_NAMES, metric_values
from hilbench.compare.sides import CAMPAIGN_FOLDER, CaseKey, Side
from hilbench.history.build import BuildIdentity

SCHEMA_VERSION = "1"
CLASSES = (PASS, FAIL, TIMING, CRASHED)
CLOCKS = ("realtime", "lockstep")

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (k TEXT PRIMARY KEY, v TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS builds (
    id INTEGER PRIMARY KEY, fingerprint TEXT NOT NULL UNIQUE, name TEXT NOT NULL,
    binary_sha256 TEXT, options TEXT NOT NULL, controller TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS entries (
    id INTEGER PRIMARY KEY, time REAL NOT NULL, added_at REAL NOT NULL, suite TEXT NOT NULL,
    kind TEXT NOT NULL, source TEXT NOT NULL, digest TEXT NOT NULL UNIQUE,
    build_id INTEGER REFERENCES builds(id), build_name TEXT NOT NULL, clock TEXT NOT NULL,
    runs INTEGER NOT NULL, failed INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS cases (
    id INTEGER PRIMARY KEY, scenario TEXT NOT NULL, seed INTEGER NOT NULL,
    driver TEXT NOT NULL, fault TEXT NOT NULL, UNIQUE (scenario, seed, driver, fault));
CREATE TABLE IF NOT EXISTS runs (
    entry_id INTEGER NOT NULL REFERENCES entries(id), case_id INTEGER NOT NULL,
    build_id INTEGER, clock INTEGER NOT NULL, cls INTEGER NOT NULL,
    {", ".join(f"{m} REAL" for m in METRIC_NAMES)},
    failed TEXT, reproduce TEXT);
CREATE INDEX IF NOT EXISTS runs_by_case ON runs (case_id, entry_id);
CREATE INDEX IF NOT EXISTS entries_by_time ON entries (suite, time);
"""


class HistoryError(ValueError):
    """A history database that cannot be used, or an entry added twice; names the file."""


@dataclass(frozen=True)
class Entry:
    """One folder added: a night of one suite."""

    id: int
    time: float
    suite: str
    kind: str
    source: str
    build_id: int | None
    build_name: str
    clock: str
    runs: int
    failed: int


class RunRow(NamedTuple):
    """What the history keeps of one run (a tuple: a year of nights is ~10^5 of them)."""

    entry_id: int
    case: CaseKey
    build_id: int | None
    clock: str
    cls: str
    metrics: dict[str, float | None]
    failed: tuple[str, ...]
    reproduce: str | None


def side_digest(side: Side) -> str:
    """A fingerprint of a folder's results: the same folder cannot be added twice."""
    h = hashlib.sha256()
    for r in sorted(side.runs, key=lambda r: r.run_key):
        h.update(r.run_key.encode())
        h.update(json.dumps(r.record, sort_keys=True, default=str).encode())
    return h.hexdigest()[:32]


def default_suite(side: Side) -> str:
    """A campaign's name; for a run folder, the folder its scenario files share."""
    if side.kind == CAMPAIGN_FOLDER:
        return side.name
    parents = {Path(str(r.record.get("scenario_path", ""))).parent.name
               for r in side.runs if r.record is not None}
    return parents.pop() if len(parents) == 1 and "" not in parents else "runs"


class HistoryDB:
    """The history file; one writer at a time (SQLite serialises the nightly jobs)."""

    def __init__(self, path: Path, create: bool = True) -> None:
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise HistoryError(f"{self.path}: no history database (add a night with "
                               f"`hilbench history add DIR --db {self.path}`)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.db = sqlite3.connect(self.path, isolation_level=None, timeout=60)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=FULL")
            self.db.executescript(_SCHEMA)
            version = self.db.execute("SELECT v FROM meta WHERE k = 'schema'").fetchone()
            if version is None:
                self.db.execute("INSERT INTO meta VALUES ('schema', ?)", (SCHEMA_VERSION,))
            elif version[0] != SCHEMA_VERSION:
                raise HistoryError(f"{self.path}: history schema {version[0]}, this hilbench "
                                   f"reads {SCHEMA_VERSION}")
        except sqlite3.DatabaseError as exc:
            raise HistoryError(f"{self.path}: not a history database ({exc})") from None
        self._cases: dict[CaseKey, int] = {}

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> HistoryDB:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- writing ---------------------------------------------------------------------
    def _build_id(self, b: BuildIdentity, name: str | None) -> int:
        row = self.db.execute("SELECT id FROM builds WHERE fingerprint = ?",
                              (b.fingerprint,)).fetchone()
        if row is not None:
            if name:
                self.db.execute("UPDATE builds SET name = ? WHERE id = ?", (name, row[0]))
            return row[0]
        cur = self.db.execute("INSERT INTO builds (fingerprint, name, binary_sha256, options, "
                              "controller) VALUES (?, ?, ?, ?, ?)",
                              (b.fingerprint, name or b.name, b.binary_sha256, b.options,
                               b.controller))
        return int(cur.lastrowid)

    def _case_id(self, key: CaseKey) -> int:
        if key in self._cases:
            return self._cases[key]
        self.db.execute("INSERT OR IGNORE INTO cases (scenario, seed, driver, fault) "
                        "VALUES (?, ?, ?, ?)", tuple(key))
        cid = self.db.execute("SELECT id FROM cases WHERE scenario = ? AND seed = ? AND "
                              "driver = ? AND fault = ?", tuple(key)).fetchone()[0]
        self._cases[key] = cid
        return cid

    def add(self, side: Side, *, suite: str | None = None, build_name: str | None = None,
            when: float | None = None) -> Entry:
        """Add one folder's runs as one entry, in one transaction (all of it or nothing)."""
        digest = side_digest(side)
        known = self.db.execute("SELECT id, source FROM entries WHERE digest = ?",
                                (digest,)).fetchone()
        if known is not None:
            raise HistoryError(f"{side.path}: these results are already in {self.path} "
                               f"(entry {known[0]}, added from {known[1]})")
        if when is None:
            marker = side.path / ("campaign.sqlite" if side.kind == CAMPAIGN_FOLDER
                                  else "results.json")
            when = marker.stat().st_mtime
        suite = suite or default_suite(side)
        clocks = side.clocks
        self.db.execute("BEGIN IMMEDIATE")
        try:
            build_ids = {fp: self._build_id(b, build_name) for fp, b in side.builds.items()}
            main = side.build()
            name = build_name or (main.name if main else
                                  f"{len(side.builds)} builds" if side.builds else "none")
            failed = sum(r.cls == FAIL for r in side.runs)
            cur = self.db.execute(
                "INSERT INTO entries (time, added_at, suite, kind, source, digest, build_id, "
                "build_name, clock, runs, failed) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (when, time.time(), suite, side.kind, str(side.path.resolve()), digest,
                 build_ids.get(main.fingerprint) if main else None, name,
                 "/".join(sorted(clocks)) or "-", len(side.runs), failed))
            entry_id = int(cur.lastrowid)
            rows = []
            for r in side.runs:
                values = metric_values(r.record) if r.record is not None else {}
                failed_names = ",".join(r.failed_verdicts) or None
                rows.append((entry_id, self._case_id(r.key), build_ids.get(r.build),
                             CLOCKS.index(r.clock) if r.clock in CLOCKS else 0,
                             CLASSES.index(r.cls),
                             *(values.get(m) for m in METRIC_NAMES), failed_names,
                             r.reproduce if r.cls == FAIL else None))
            marks = ", ".join("?" * (7 + len(METRIC_NAMES)))
            self.db.executemany(f"INSERT INTO runs VALUES ({marks})", rows)
            self.db.execute("COMMIT")
        except BaseException:
            self.db.execute("ROLLBACK")
            self._cases.clear()
            raise
        return self.entry(entry_id)

    # --- reading ---------------------------------------------------------------------
    def entry(self, entry_id: int) -> Entry:
        row = self.db.execute("SELECT id, time, suite, kind, source, build_id, build_name, "
                              "clock, runs, failed FROM entries WHERE id = ?",
                              (entry_id,)).fetchone()
        return Entry(*row)

    def entries(self, suite: str | None = None, last: int | None = None) -> list[Entry]:
        """Entries in time order (optionally one suite's, optionally the last N)."""
        sql = ("SELECT id, time, suite, kind, source, build_id, build_name, clock, runs, "
               "failed FROM entries")
        args: tuple = ()
        if suite is not None:
            sql += " WHERE suite = ?"
            args = (suite,)
        rows = [Entry(*r) for r in self.db.execute(sql + " ORDER BY time, id", args)]
        return rows[-last:] if last else rows

    def suites(self) -> list[str]:
        return [s for (s,) in self.db.execute("SELECT DISTINCT suite FROM entries ORDER BY 1")]

    def builds(self) -> dict[int, tuple[str, str, str | None]]:
        """build id -> (name, fingerprint, binary sha256)."""
        return {i: (n, fp, h) for i, n, fp, h in
                self.db.execute("SELECT id, name, fingerprint, binary_sha256 FROM builds")}

    def runs(self, entry_ids: Sequence[int]) -> list[RunRow]:
        """Every run of these entries."""
        if not entry_ids:
            return []
        cases = {i: CaseKey(s, seed, d, f) for i, s, seed, d, f in
                 self.db.execute("SELECT id, scenario, seed, driver, fault FROM cases")}
        self.db.execute("CREATE TEMP TABLE IF NOT EXISTS wanted (id INTEGER PRIMARY KEY)")
        self.db.execute("DELETE FROM wanted")
        self.db.executemany("INSERT INTO wanted VALUES (?)", [(i,) for i in entry_ids])
        cols = ", ".join(METRIC_NAMES)
        n = len(METRIC_NAMES)
        return [RunRow(row[0], cases[row[1]], row[2], CLOCKS[row[3]], CLASSES[row[4]],
                       dict(zip(METRIC_NAMES, row[5:5 + n], strict=True)),
                       tuple(row[5 + n].split(",")) if row[5 + n] else (), row[6 + n])
                for row in self.db.execute(
                    f"SELECT entry_id, case_id, build_id, clock, cls, {cols}, failed, "
                    f"reproduce FROM runs WHERE entry_id IN (SELECT id FROM wanted)")]

    def observations(self, fingerprints: Iterable[str], exclude_sources: Iterable[Path] = ()
                     ) -> dict[tuple[str, CaseKey], list[tuple[str, str]]]:
        """(build fingerprint, case) -> [(clock, class)] of every run of these builds,
        leaving out entries added from `exclude_sources` (the folders being compared)."""
        fps = list(fingerprints)
        if not fps:
            return {}
        skip = {str(Path(p).resolve()) for p in exclude_sources}
        marks = ", ".join("?" * len(fps))
        out: dict[tuple[str, CaseKey], list[tuple[str, str]]] = {}
        for fp, src, s, seed, d, f, clock, cls in self.db.execute(
                f"SELECT b.fingerprint, e.source, c.scenario, c.seed, c.driver, c.fault, "
                f"r.clock, r.cls FROM runs r JOIN builds b ON b.id = r.build_id "
                f"JOIN entries e ON e.id = r.entry_id JOIN cases c ON c.id = r.case_id "
                f"WHERE b.fingerprint IN ({marks})", fps):
            if src in skip:
                continue
            out.setdefault((fp, CaseKey(s, seed, d, f)), []).append((CLOCKS[clock],
                                                                     CLASSES[cls]))
        return out

    def last_good(self, suite: str | None = None) -> Entry | None:
        """The latest entry (of `suite`) in which no run failed and whose folder exists."""
        for e in reversed(self.entries(suite)):
            if e.failed == 0 and e.runs > 0 and os.path.isdir(e.source):
                return e
        return None
