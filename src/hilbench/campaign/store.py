"""The campaign's durable store: SQLite in WAL mode with synchronous=FULL.

Each attempt's outcome is committed the moment it comes back, in one
transaction with the run's final row when the run is finished, so a SIGKILL
at any instant leaves either the whole commit or none of it. A run is final
when it was judged (done), or when it crashed the bench twice (the crash is
retried once). The `runs` table has one row per planned key, so a resumed
campaign cannot record a run twice.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hilbench.campaign.execute import CRASHED, DONE, RunOutcome

STORE_FILE = "campaign.sqlite"
#: Attempts a run gets when it crashes the bench (the first, and one retry).
MAX_ATTEMPTS = 2

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (k TEXT PRIMARY KEY, v TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS plan (
    key TEXT PRIMARY KEY, idx INTEGER NOT NULL, factors TEXT NOT NULL, fault TEXT,
    fault_args TEXT NOT NULL, scenario_path TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS attempts (
    id INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT NOT NULL REFERENCES plan(key),
    attempt INTEGER NOT NULL, status TEXT NOT NULL, outcome TEXT NOT NULL,
    finished_at REAL NOT NULL, UNIQUE (key, attempt));
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY REFERENCES plan(key), status TEXT NOT NULL, attempts INTEGER NOT NULL,
    record TEXT, outcome TEXT NOT NULL, finished_at REAL NOT NULL);
"""


class StoreMismatch(RuntimeError):
    """The store belongs to another campaign or another version of the campaign file."""


@dataclass(frozen=True)
class PlanRow:
    """A planned run as the store keeps it (enough to summarise without the file)."""

    key: str
    index: int
    factors: dict[str, Any]
    fault: dict[str, Any] | None
    fault_args: list[str]
    scenario_path: str


@dataclass(frozen=True)
class FinalRun:
    """A finished run: judged (record set) or crashed twice (record None)."""

    key: str
    status: str
    attempts: int
    record: dict[str, Any] | None
    outcome: dict[str, Any]


class CampaignStore:
    """One campaign's SQLite file; use from one thread (the campaign's main loop)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(path, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.execute("PRAGMA foreign_keys=ON")
        self.db.executescript(_SCHEMA)

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the plan --------------------------------------------------------------------
    def meta(self) -> dict[str, str]:
        return dict(self.db.execute("SELECT k, v FROM meta"))

    def has_plan(self) -> bool:
        return self.db.execute("SELECT COUNT(*) FROM plan").fetchone()[0] > 0

    def save_plan(self, name: str, digest: str, rows: Iterable[PlanRow],
                  extra: dict[str, str] | None = None) -> None:
        """Record the plan once; a later start must bring the same plan (same digest)."""
        known = self.meta()
        if known.get("digest"):
            if known["digest"] != digest or known.get("name") != name:
                raise StoreMismatch(
                    f"{self.path} holds campaign {known.get('name')!r} with plan "
                    f"{known['digest']}, not {name!r} with plan {digest}: the campaign file "
                    f"changed since the first start; use another --out for the new plan")
            return
        with self._tx():
            for k, v in {"name": name, "digest": digest, "created": str(time.time()),
                         **(extra or {})}.items():
                self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (k, v))
            self.db.executemany(
                "INSERT INTO plan VALUES (?, ?, ?, ?, ?, ?)",
                [(r.key, r.index, json.dumps(r.factors), json.dumps(r.fault),
                  json.dumps(r.fault_args), r.scenario_path) for r in rows])

    def plan(self) -> list[PlanRow]:
        return [PlanRow(k, i, json.loads(f), json.loads(fa) if fa else None, json.loads(args), sp)
                for k, i, f, fa, args, sp in
                self.db.execute("SELECT key, idx, factors, fault, fault_args, scenario_path "
                                "FROM plan ORDER BY idx")]

    # --- progress --------------------------------------------------------------------
    def finished_keys(self) -> set[str]:
        return {k for (k,) in self.db.execute("SELECT key FROM runs")}

    def crash_count(self, key: str) -> int:
        return self.db.execute("SELECT COUNT(*) FROM attempts WHERE key = ? AND status = ?",
                               (key, CRASHED)).fetchone()[0]

    def commit(self, outcome: RunOutcome) -> bool:
        """Commit one attempt; True when that made the run final (no retry due)."""
        final = outcome.status == DONE or outcome.attempt >= MAX_ATTEMPTS
        now = time.time()
        payload = json.dumps(outcome.as_dict(record=False))
        with self._tx():
            self.db.execute("INSERT INTO attempts (key, attempt, status, outcome, finished_at) "
                            "VALUES (?, ?, ?, ?, ?)",
                            (outcome.key, outcome.attempt, outcome.status, payload, now))
            if final:
                self.db.execute("INSERT INTO runs VALUES (?, ?, ?, ?, ?, ?)",
                                (outcome.key, outcome.status, outcome.attempt,
                                 json.dumps(outcome.record) if outcome.record else None,
                                 payload, now))
        return final

    def final_runs(self) -> list[FinalRun]:
        return [FinalRun(k, s, a, json.loads(r) if r else None, json.loads(o))
                for k, s, a, r, o in self.db.execute(
                    "SELECT runs.key, status, attempts, record, outcome FROM runs "
                    "JOIN plan ON plan.key = runs.key ORDER BY plan.idx")]

    def attempts(self) -> list[tuple[str, int, str]]:
        return list(self.db.execute("SELECT key, attempt, status FROM attempts ORDER BY id"))

    def _tx(self) -> _Transaction:
        return _Transaction(self.db)


class _Transaction:
    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def __enter__(self) -> None:
        self.db.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self.db.execute("COMMIT" if exc_type is None else "ROLLBACK")
