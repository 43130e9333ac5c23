"""One side of a comparison: a `hilbench run --out` folder or a campaign folder, as cases.

A case is what a run is, minus the build that ran it: scenario, seed, driver and fault.
Two builds on the same plan run the same cases; a campaign's run keys cannot match them
(they hash the controller too), so cases are matched by these four.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from hilbench.campaign.design import NO_FAULT, fault_arg
from hilbench.campaign.summary import CRASHED, FAIL, PASS, TIMING, TIMING_VERDICT, record_class
from hilbench.history.build import BuildIdentity, identity_of
from hilbench.reports.results import reproduce_command

RUN_FOLDER, CAMPAIGN_FOLDER = "run folder", "campaign folder"
#: The driver level of a `hilbench run` case: the scenario's own driver.
SCENARIO_DRIVER = "scenario"
JUDGED = (PASS, FAIL, TIMING)


class SideError(ValueError):
    """A folder that is not a result folder, or that cannot be read; names the file."""


class CaseKey(NamedTuple):
    """What a run is, whatever build ran it."""

    scenario: str
    seed: int
    driver: str
    fault: str  # the injected faults in `--fault` form joined by " + ", or "none"

    def label(self) -> str:
        """`ahead seed 0`, with the driver and fault when they are not the defaults."""
        parts = [f"{self.scenario} seed {self.seed}"]
        if self.driver != SCENARIO_DRIVER:
            parts.append(f"driver {self.driver}")
        if self.fault != NO_FAULT:
            parts.append(f"fault {self.fault}")
        return ", ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        return self._asdict()


#: Verdicts that judge the bench, not the build: TIMING_DEGRADED (real time fell behind)
#: and LOCKSTEP_ESCAPE (the DUT left virtual time). A run failing one is evidence neither way.
BENCH_VERDICTS = (TIMING_VERDICT, "lockstep")


def run_class(record: dict[str, Any] | None) -> str:
    """The campaign summary's class of a record, except that a run whose bench clock failed
    (TIMING_DEGRADED, LOCKSTEP_ESCAPE) is `timing` whatever else failed with it: a starved
    DUT's timeouts are the bench's doing, not the build's."""
    cls = record_class(record)
    if cls == FAIL and record is not None and any(
            not v["passed"] and v["name"] in BENCH_VERDICTS for v in record["verdicts"]):
        return TIMING
    return cls


def fault_text(faults: list[dict[str, Any]] | None) -> str:
    """A run's faults as one string (`--fault` form, in order), "none" without any."""
    return " + ".join(fault_arg(f) for f in faults) if faults else NO_FAULT


@dataclass
class CaseRun:
    """One run of a case on one side: its record (None when it crashed) and class."""

    key: CaseKey
    record: dict[str, Any] | None
    cls: str
    factors: dict[str, str]
    clock: str
    run_key: str = ""  # the campaign's run key, or the run folder's name
    build: str = ""  # the fingerprint of the build that ran it ("" without a record)

    @property
    def judged(self) -> bool:
        """Counted in a failure rate (pass, fail, timing: the campaign summary's rule)."""
        return self.cls in JUDGED

    @property
    def decisive(self) -> bool:
        """Evidence about the build: passed or failed on a clock that held."""
        return self.cls in (PASS, FAIL)

    @property
    def failed_verdicts(self) -> dict[str, str]:
        """Failed verdicts of the build (not the bench's own), name -> detail."""
        if self.record is None:
            return {}
        return {v["name"]: v.get("detail", "") for v in self.record["verdicts"]
                if not v["passed"] and v["name"] not in BENCH_VERDICTS}

    @property
    def reproduce(self) -> str:
        return reproduce_command(self.record) if self.record is not None else ""


@dataclass
class Side:
    """Everything compare needs of one folder."""

    path: Path
    kind: str
    name: str  # the campaign's name, or the folder's
    runs: list[CaseRun]
    planned: list[CaseKey]  # a campaign's plan; a run folder's runs
    builds: dict[str, BuildIdentity] = field(default_factory=dict)  # fingerprint -> build
    plan_note: str = ""

    @property
    def clocks(self) -> set[str]:
        return {r.clock for r in self.runs if r.record is not None}

    def by_case(self) -> dict[CaseKey, list[CaseRun]]:
        out: dict[CaseKey, list[CaseRun]] = {}
        for r in self.runs:
            out.setdefault(r.key, []).append(r)
        return out

    def build(self) -> BuildIdentity | None:
        """The side's build when all its runs had one (else None: a mixed folder)."""
        return next(iter(self.builds.values())) if len(self.builds) == 1 else None


def _clock(record: dict[str, Any] | None) -> str:
    if record is None:
        return ""
    return str((record.get("timing") or {}).get("clock", "realtime"))


def _add_build(builds: dict[str, BuildIdentity], record: dict[str, Any] | None,
               cache: dict[tuple[str, str | None], BuildIdentity]) -> str:
    """Note the build of `record` in `builds`; its fingerprint ("" without a record)."""
    if record is None:
        return ""
    # One hash per distinct controller, not per run (a binary is hashed at most once).
    k = (str(record.get("dut")), record.get("dut_sha256"))
    if k not in cache:
        cache[k] = identity_of(record)
    b = cache[k]
    builds.setdefault(b.fingerprint, b)
    return b.fingerprint


def load_run_folder(path: Path) -> Side:
    """A `hilbench run --out` folder (results.json) as a side."""
    from hilbench.reports.run_data import load_results

    try:
        records = load_results(path)
    except ValueError as exc:
        raise SideError(str(exc)) from None
    runs, builds, cache = [], {}, {}
    for r in records:
        key = CaseKey(str(r["scenario"]), int(r["seed"]), SCENARIO_DRIVER,
                      fault_text(r.get("faults")))
        kinds = "+".join(f.get("kind", "?") for f in r.get("faults") or ()) or NO_FAULT
        runs.append(CaseRun(key, r, run_class(r),
                            {"scenario": key.scenario, "fault": kinds, "seed": str(key.seed)},
                            _clock(r), Path(str(r.get("run_dir", ""))).name,
                            _add_build(builds, r, cache)))
    return Side(Path(path), RUN_FOLDER, Path(path).resolve().name, runs,
                [r.key for r in runs], builds)


def load_campaign_folder(path: Path) -> Side:
    """A campaign folder (campaign.sqlite) as a side: its plan and its finished runs."""
    from hilbench.campaign.engine import store_path

    db_path = store_path(Path(path))
    try:
        # Read-only: comparing must not change either side (nor need write access to it).
        db = sqlite3.connect(f"{db_path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            meta = dict(db.execute("SELECT k, v FROM meta"))
            plan = list(db.execute("SELECT key, factors, fault FROM plan ORDER BY idx"))
            finished = list(db.execute("SELECT runs.key, record FROM runs JOIN plan ON "
                                       "plan.key = runs.key ORDER BY plan.idx"))
        finally:
            db.close()
    except sqlite3.Error as exc:
        raise SideError(f"{db_path}: not a readable campaign store ({exc})") from None
    planned: dict[str, tuple[CaseKey, dict[str, str]]] = {}
    for run_key, factors_json, fault_json in plan:
        factors = json.loads(factors_json)
        fault = json.loads(fault_json) if fault_json else None
        key = CaseKey(str(factors["scenario"]), int(factors["seed"]), str(factors["driver"]),
                      fault_arg(fault) if fault else NO_FAULT)
        planned[run_key] = key, {k: str(v) for k, v in factors.items()}
    runs, builds, cache = [], {}, {}
    for run_key, record_json in finished:
        record = json.loads(record_json) if record_json else None
        key, factors = planned[run_key]
        runs.append(CaseRun(key, record, run_class(record) if record else CRASHED, factors,
                            _clock(record), run_key, _add_build(builds, record, cache)))
    return Side(Path(path), CAMPAIGN_FOLDER, meta.get("name", Path(path).name), runs,
                [k for k, _ in planned.values()], builds,
                plan_note=f"{len(planned)} planned, {len(runs)} finished")


def load_side(path: Path) -> Side:
    """A run folder or a campaign folder, whichever `path` is."""
    path = Path(path)
    if (path / "campaign.sqlite").is_file():
        return load_campaign_folder(path)
    if (path / "results.json").is_file():
        return load_run_folder(path)
    if not path.exists():
        raise SideError(f"{path}: no such folder")
    raise SideError(f"{path}: neither a run folder (results.json, from `hilbench run --out`) "
                    f"nor a campaign folder (campaign.sqlite, from `hilbench campaign`)")
