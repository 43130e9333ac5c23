"""`hilbench perf compare`: compare of two 500-run campaigns; a year of nightly history.

The folders are synthetic: 500 real runs take hours here. Their records are copies of
one real record (a lockstep run of the reference controller on the short campaign
scenario, made at the start) with the scenario, seed, driver, fault, metrics and
verdicts of each planned run filled in; the campaign folders are real campaign stores
(the plan and the runs tables that `hilbench campaign` writes). CAND fails more often
under one fault kind, so the per-factor test has something to find.

Figures: the compare's wall time (load both folders, compare, write the page, JSON and
JUnit) and its peak Python memory (tracemalloc, a separate pass, since tracing slows
it); the history of 365 nights, each the six-run safety suite (lockstep) and one
500-run real-time campaign with a few flaky cases: time to add the nights, the
database's size, and the time to draw history.html for every night and for the last 30.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import random
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hilbench.campaign.design import NO_FAULT, fault_arg
from hilbench.campaign.summary import FAIL, PASS
from hilbench.compare.sides import CAMPAIGN_FOLDER, RUN_FOLDER, CaseKey, CaseRun, Side, run_class
from hilbench.history.build import BuildIdentity

SCENARIOS = ("ahead", "behind", "front_left", "front_right", "cylinder_near")
DRIVERS = ("scenario", "forward")
SEEDS = tuple(range(10))
FAULT_KINDS = (NO_FAULT, "sonar_miss", "can_delay", "sonar_ghost", "can_drop")
SAFETY = ("ahead", "behind", "front_left", "front_right", "rear_left", "rear_right")
NIGHTS = 365
#: Failure rate per fault kind on BASE; CAND fails more under this one.
BASE_RATE, WORSE_KIND, WORSE_RATE = 0.05, "sonar_miss", 0.30
#: Real-time campaign cases that are flaky (fail about this often whatever the build).
FLAKY_CASES, FLAKY_RATE = 8, 0.3
#: A new build every this many nights.
BUILD_EVERY = 7


def template_record(out: Path) -> dict[str, Any]:
    """One real record: a lockstep run of the reference controller (about 5 s)."""
    from hilbench.nodes.dut import REFERENCE_DUT
    from hilbench.resources import CAMPAIGNS_DIR
    from hilbench.runner import RunOptions, run_scenario
    from hilbench.scenario import load_scenario

    scenario = load_scenario(CAMPAIGNS_DIR / "scenarios" / "cylinder_near.toml")
    result = run_scenario(scenario, RunOptions(controller=REFERENCE_DUT, out_dir=out,
                                               clock="lockstep"))
    return result.as_record()


def _fault(kind: str) -> dict[str, Any] | None:
    if kind == NO_FAULT:
        return None
    return {"kind": kind, "target": "all", "start": 1.0, "duration": 1.5}


def _build(n: int) -> BuildIdentity:
    digest = hashlib.sha256(f"build {n}".encode()).hexdigest()
    return BuildIdentity(name=f"nightly-{n}", binary_sha256=digest, options="--can {can}",
                         controller=f"/builds/{n}/wheelchair-assist --can {{can}}")


def make_record(template: str, build: BuildIdentity, key: CaseKey, fault: dict | None,
                failed: bool, rng: random.Random, clock: str) -> dict[str, Any]:
    """A copy of the real record as the run of `key` by `build` would have written it."""
    r = json.loads(template)
    r.update(scenario=key.scenario, seed=key.seed, dut=build.controller,
             dut_sha256=build.binary_sha256, faults=[fault] if fault else [],
             scenario_path=f"/synthetic/{key.scenario}.toml")
    r["timing"]["clock"] = clock
    clearance = (0.3 if failed else 0.5) + rng.uniform(-0.01, 0.01)
    r["metrics"].update(min_clearance_m=clearance,
                        longitudinal_assist_s=round(rng.uniform(1.0, 3.0), 2),
                        lateral_assist_s=round(rng.uniform(0.0, 1.0), 2),
                        commands_altered=rng.randint(50, 150))
    for v in r["verdicts"]:
        if v["name"] == "min_clearance":
            v["passed"] = not failed
            v["detail"] = f"minimum clearance {clearance:.3f} m"
            v["data"] = {"min": clearance}
    if failed and not any(v["name"] == "min_clearance" for v in r["verdicts"]):
        r["verdicts"].append({"name": "min_clearance", "passed": False,
                              "detail": f"minimum clearance {clearance:.3f} m",
                              "data": {"min": clearance}})
    r["passed"] = all(v["passed"] for v in r["verdicts"])
    return r


def _hash_unit(*what: object) -> float:
    """A number in [0, 1) fixed by `what`: the same every night for one build and case."""
    return int(hashlib.sha256(repr(what).encode()).hexdigest()[:8], 16) / 2**32


def _plan() -> list[tuple[CaseKey, dict[str, str], dict | None]]:
    out = []
    for s in SCENARIOS:
        for d in DRIVERS:
            for seed in SEEDS:
                for kind in FAULT_KINDS:
                    fault = _fault(kind)
                    key = CaseKey(s, seed, d, fault_arg(fault) if fault else NO_FAULT)
                    factors = {"scenario": s, "driver": d, "fault": kind, "seed": str(seed),
                               "target": fault["target"] if fault else NO_FAULT}
                    out.append((key, factors, fault))
    return out


def _rate(kind: str, worse: bool) -> float:
    return WORSE_RATE if worse and kind == WORSE_KIND else BASE_RATE


def write_campaign(folder: Path, build: BuildIdentity, template: str, worse: bool,
                   seed: int) -> Path:
    """A 500-run campaign folder (a real campaign store) of synthetic records."""
    from hilbench.campaign.store import CampaignStore, PlanRow

    rng = random.Random(seed)
    folder.mkdir(parents=True, exist_ok=True)
    rows, records = [], []
    for i, (key, factors, fault) in enumerate(_plan()):
        run_key = f"{key.scenario}-s{key.seed}-{hashlib.sha256(repr((key, build.name)).encode()).hexdigest()[:10]}"  # noqa: E501
        rows.append(PlanRow(run_key, i, {**factors, "seed": key.seed}, fault,
                            [fault_arg(fault)] if fault else [], f"/synthetic/{key.scenario}"))
        failed = rng.random() < _rate(factors["fault"], worse)
        records.append((run_key, make_record(template, build, key, fault, failed, rng,
                                             "realtime")))
    with CampaignStore(folder / "campaign.sqlite") as store:
        store.save_plan("perf-nightly", hashlib.sha256(build.name.encode()).hexdigest()[:16],
                        rows)
        store.db.execute("BEGIN")
        store.db.executemany("INSERT INTO runs VALUES (?, 'done', 1, ?, '{}', 0)",
                             [(k, json.dumps(r)) for k, r in records])
        store.db.execute("COMMIT")
    return folder


def _timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    value = fn()
    return time.perf_counter() - t0, value


def bench_compare(base: Path, cand: Path, out: Path, repeat: int) -> dict[str, float]:
    """Load, compare and write (page, JSON, JUnit) twice over: timed, then traced."""
    from hilbench.compare.engine import compare
    from hilbench.compare.junit import write_junit
    from hilbench.compare.page import write_page
    from hilbench.compare.sides import load_side

    def once() -> dict[str, float]:
        t_load, sides = _timed(lambda: (load_side(base), load_side(cand)))
        t_cmp, result = _timed(lambda: compare(*sides))

        def write() -> Path:
            out.mkdir(parents=True, exist_ok=True)
            (out / "compare.json").write_text(json.dumps(result.as_dict()))
            write_junit(result, out / "compare-junit.xml")
            return write_page(result, out)

        t_write, page = _timed(write)
        return {"load_s": t_load, "compare_s": t_cmp, "write_s": t_write,
                "total_s": t_load + t_cmp + t_write, "page_mb": page.stat().st_size / 1e6,
                "regressed": sum(r.status == "regressed" for r in result.cases),
                "significant": sum(f.significant for f in result.factors)}

    load_side(base)  # imports and the file cache warm: the figures are compare's own
    best = min((once() for _ in range(repeat)), key=lambda f: f["total_s"])
    tracemalloc.start()
    once()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    best["peak_mb"] = peak / 1e6
    return best


def _night_sides(night: int, template: str, rng: random.Random, flaky: set[CaseKey]
                 ) -> list[Side]:
    build = _build(night // BUILD_EVERY)
    fp = build.fingerprint
    # Every fourth build stops too close in the safety suite's longitudinal cases.
    bad = (night // BUILD_EVERY) % 4 == 3
    safety = []
    for s in SAFETY:
        key = CaseKey(s, 0, "scenario", NO_FAULT)
        failed = bad and s in ("ahead", "behind")
        rec = make_record(template, build, key, None, failed, rng, "lockstep")
        safety.append(CaseRun(key, rec, run_class(rec), {"scenario": s}, "lockstep", s, fp))
    runs = []
    for key, factors, fault in _plan():
        if key in flaky:
            failed = rng.random() < FLAKY_RATE
        else:
            # A build fails a case every night or never: broken, not flaky.
            failed = _hash_unit(build.name, key) < BASE_RATE / 2
        rec = make_record(template, build, key, fault, failed, rng, "realtime")
        runs.append(CaseRun(key, rec, FAIL if not rec["passed"] else PASS, factors, "realtime",
                            f"{key.scenario}-{key.seed}-{factors['fault']}", fp))
    return [Side(Path(f"/synthetic/night{night}/safety"), RUN_FOLDER, "safety", safety,
                 [r.key for r in safety], {fp: build}),
            Side(Path(f"/synthetic/night{night}/campaign"), CAMPAIGN_FOLDER, "nightly", runs,
                 [r.key for r in runs], {fp: build})]


def bench_history(folder: Path, template: str, nights: int = NIGHTS) -> dict[str, float]:
    """`nights` nights added to a fresh database, then history.html drawn."""
    from hilbench.history.page import write_page
    from hilbench.history.store import HistoryDB
    from hilbench.history.view import load_view

    rng = random.Random(5)
    flaky = {k for k, _, _ in rng.sample(_plan(), FLAKY_CASES)}
    db_path = folder / "history.sqlite"
    t0 = time.time() - nights * 86400
    add_s = 0.0
    with HistoryDB(db_path) as db:
        for night in range(nights):
            for side in _night_sides(night, template, rng, flaky):
                dt, _ = _timed(lambda side=side, night=night: db.add(
                    side, when=t0 + night * 86400 + (0 if side.name == "safety" else 3600)))
                add_s += dt
            if night % 73 == 72:
                print(f"  {night + 1} nights added ({add_s:.1f} s so far)", flush=True)
        db.db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        runs = db.db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        t_view, view = _timed(lambda: load_view(db))
        t_page, page = _timed(lambda: write_page(view, folder / "page", "perf"))
        t_last, _ = _timed(lambda: write_page(load_view(db, last=60), folder / "page30",
                                              "perf"))
    return {"nights": nights, "runs": runs, "add_s": add_s, "db_mb": db_path.stat().st_size / 1e6,
            "bytes_per_run": db_path.stat().st_size / runs, "view_s": t_view,
            "page_s": t_page, "page_mb": page.stat().st_size / 1e6, "last30_s": t_last,
            "flaky_found": len(view.flaky), "changed": len(view.changed)}


def main(args: argparse.Namespace) -> int:
    repeat = max(1, getattr(args, "repeat", 1) or 1)
    with tempfile.TemporaryDirectory(prefix="hil-perf-compare-") as tmp:
        root = Path(tmp)
        print("one real lockstep run for the record template ...", flush=True)
        template = json.dumps(template_record(root / "template"))
        print(f"record template: {len(template)} bytes of JSON", flush=True)
        base = write_campaign(root / "base", _build(1), template, worse=False, seed=1)
        cand = write_campaign(root / "cand", _build(2), template, worse=True, seed=2)
        f = bench_compare(base, cand, root / "out", repeat)
        runs = len(_plan())
        print(f"\ncompare of two {runs}-run campaigns (synthetic records, best of {repeat}):")
        print(f"  load both {f['load_s']:.2f} s, compare {f['compare_s']:.2f} s, write page/"
              f"JSON/JUnit {f['write_s']:.2f} s: total {f['total_s']:.2f} s "
              f"({1e3 * f['total_s'] / (2 * runs):.2f} ms per run)")
        print(f"  peak Python memory {f['peak_mb']:.1f} MB (tracemalloc); page "
              f"{f['page_mb']:.2f} MB; {f['regressed']} regressed cases, {f['significant']} "
              f"significant factor rows")
        print(f"\nhistory: {NIGHTS} nights of the safety suite (6 lockstep runs) and a "
              f"{runs}-run real-time campaign ...", flush=True)
        h = bench_history(root, template)
        print(f"  {h['runs']} runs added in {h['add_s']:.1f} s "
              f"({1e3 * h['add_s'] / (2 * NIGHTS):.0f} ms per entry)")
        print(f"  database {h['db_mb']:.1f} MB ({h['bytes_per_run']:.0f} bytes per run)")
        print(f"  history.html of every night: read {h['view_s']:.2f} s + draw "
              f"{h['page_s']:.2f} s, {h['page_mb']:.2f} MB; last 60 entries (30 nights): "
              f"{h['last30_s']:.2f} s (ratio {(h['view_s'] + h['page_s']) / h['last30_s']:.1f}x)")
        print(f"  found {h['flaky_found']} flaky cases (planted {FLAKY_CASES}) and "
              f"{h['changed']} changed cases")
    return 0
