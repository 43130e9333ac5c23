"""Campaign machinery without real-time runs: files, designs, store, summary, crash handling."""

from __future__ import annotations

import collections
import textwrap
from pathlib import Path

import pytest

from hilbench.campaign.design import NO_FAULT, fault_arg, plan, plan_digest
from hilbench.campaign.engine import plan_rows
from hilbench.campaign.execute import CRASHED, DONE, RunOutcome, RunTask, execute_run, make_task
from hilbench.campaign.spec import CampaignError, load_campaign
from hilbench.campaign.store import CampaignStore, FinalRun, StoreMismatch
from hilbench.campaign.summary import FAIL, PASS, TIMING, classify, summarise, wilson
from hilbench.faults.spec import parse_fault_arg, validate_spec
from hilbench.resources import CAMPAIGNS_DIR, SCENARIOS_DIR

BASE = """
name = "t"
seed = 3
scenarios = ["basic/open_space.toml", "safety/ahead.toml"]
seeds = [1, 2]
drivers = ["scenario", {name = "fwd", model = "keypress", timeline = [{t = 0, keys = "up"}]}]
[run]
duration = 2.0
[design]
type = "%s"
budget = %d
baseline = true
[[faults]]
kind = "world_popup"
target = "world"
start = {min = 0.5, max = 1.5, levels = 2}
ahead = [0.15, 1.5]
[[faults]]
kind = "sonar_off"
target = ["all", "sensor3"]
start = 1.0
duration = {min = 0.25, max = 1.0}
"""


def write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def campaign(tmp_path: Path, design: str = "lhs", budget: int = 24):
    return load_campaign(write(tmp_path, BASE % (design, budget)))


@pytest.mark.parametrize(("snippet", "field"), [
    ('[design]\ntype = "sobol"\nbudget = 3', "design.type"),
    ('[design]\ntype = "grid"', "design.budget"),
    ('[[faults]]\nkind = "sonar_offf"\ntarget = "all"', "faults[0].kind"),
    ('[[faults]]\nkind = "sonar_off"\ntarget = "sensor99"', "faults[0].target"),
    ('[[faults]]\nkind = "can_drop"\ntarget = "joystick"\nrate = {min = 0.1, max = 1.5}',
     "faults[0].rate"),
    ('[[faults]]\nkind = "can_drop"\ntarget = "joystick"\nrate = {min = 0.9, max = 0.1}',
     "faults[0].rate.min"),
    ('seeds = [1, -2]', "seeds[1]"),
    ('[run]\nduration = 0', "run.duration"),
    ('[run]\nclock = "fast"', "run.clock"),
    ('bogus = 1', "bogus"),
])
def test_bad_campaign_names_the_field(tmp_path: Path, snippet: str, field: str) -> None:
    top, tables = ("", snippet) if snippet.startswith("[") else (snippet, "")
    design = "" if "[design]" in snippet else "[design]\nbudget = 10\nbaseline = true\n"
    text = f'{top}\nscenarios = ["basic/open_space.toml"]\n{design}{tables}\n'
    with pytest.raises(CampaignError) as err:
        load_campaign(write(tmp_path, text))
    assert err.value.field == field, str(err.value)


def test_grid_is_the_full_product_and_respects_the_budget(tmp_path: Path) -> None:
    # 2 scenarios x 2 drivers x 2 seeds x (1 baseline + 2 starts x 2 aheads + 2 targets x 2
    # durations) = 8 x 9 = 72.
    runs = plan(campaign(tmp_path, "grid", 72))
    assert len(runs) == 72
    assert len({r.key for r in runs}) == 72
    assert sum(r.fault_name == NO_FAULT for r in runs) == 8
    with pytest.raises(CampaignError, match="72 runs") as err:
        plan(campaign(tmp_path, "grid", 71))
    assert err.value.field == "design.budget"


def test_lhs_balances_every_categorical_factor(tmp_path: Path) -> None:
    runs = plan(campaign(tmp_path, "lhs", 24))
    assert len(runs) == 24
    for factor, levels in (("scenario", 2), ("driver", 2), ("seed", 2), ("fault", 3)):
        counts = collections.Counter(r.factors()[factor] for r in runs)
        assert len(counts) == levels
        assert max(counts.values()) - min(counts.values()) <= 1, (factor, counts)
    starts = [r.fault["start"] for r in runs if r.fault_name == "world_popup"]
    assert all(0.5 <= s <= 1.5 for s in starts)


def test_sampled_designs_are_reproducible_and_seeded(tmp_path: Path) -> None:
    for design in ("random", "lhs"):
        a = plan(campaign(tmp_path, design, 20))
        b = plan(campaign(tmp_path, design, 20))
        assert [r.key for r in a] == [r.key for r in b]
    other = load_campaign(write(tmp_path, (BASE % ("lhs", 20)).replace("seed = 3", "seed = 4")))
    assert plan_digest(plan(other)) != plan_digest(plan(campaign(tmp_path, "lhs", 20)))


def test_fault_arg_reads_back_as_the_same_fault(tmp_path: Path) -> None:
    for r in plan(campaign(tmp_path, "random", 30)):
        if r.fault is None:
            continue
        again = parse_fault_arg(fault_arg(r.fault))
        assert validate_spec(again).as_table() == validate_spec(r.fault).as_table()


def test_run_scenario_file_carries_the_overrides(tmp_path: Path) -> None:
    import tomllib

    c = campaign(tmp_path, "grid", 72)
    run = next(r for r in plan(c) if r.driver.name == "fwd" and r.fault)
    task = make_task(run, c, tmp_path / "out")
    raw = tomllib.loads(task.scenario_toml)
    assert raw["duration"] == 2.0 and raw["name"] == run.scenario.name
    assert raw["driver"]["model"] == "keypress"
    # The fault is in the file (the scenario's oracles judge by its [[faults]]).
    assert raw["faults"][-1] == run.fault and task.fault_args == []
    assert task.run_dir.endswith(f"runs/{run.key}")


def test_lockstep_campaign_runs_carry_the_clock(tmp_path: Path) -> None:
    from hilbench.campaign.execute import run_command

    c = load_campaign(write(tmp_path, (BASE % ("grid", 72)).replace(
        "duration = 2.0", 'duration = 2.0\nclock = "lockstep"')))
    task = make_task(plan(c)[0], c, tmp_path / "out")
    args = run_command(task, tmp_path / "s.toml")
    assert args[args.index("--clock") + 1] == "lockstep"
    assert "--clock" not in run_command(make_task(plan(campaign(tmp_path))[0],
                                                  campaign(tmp_path), tmp_path / "o"),
                                        tmp_path / "s.toml")


def test_wilson_interval() -> None:
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-3)
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-3) and hi == pytest.approx(0.7634, abs=1e-3)
    assert wilson(0, 0) == (0.0, 1.0)


def _record(*failed: str) -> dict:
    names = ["collision", "dut_alive", "timing"]
    return {"verdicts": [{"name": n, "passed": n not in failed, "detail": n} for n in names],
            "scenario_path": "s.toml", "seed": 1, "dut": "x", "wall_s": 2.0, "run_dir": ""}


def test_timing_degraded_is_kept_apart_from_controller_failures() -> None:
    def final(*failed: str) -> FinalRun:
        return FinalRun("k", DONE, 1, _record(*failed), {})

    assert classify(final()) == PASS
    assert classify(final("timing")) == TIMING
    assert classify(final("collision", "timing")) == FAIL
    assert classify(FinalRun("k", CRASHED, 2, None, {})) == "crashed"


def _outcome(key: str, status: str, attempt: int, *failed: str) -> RunOutcome:
    return RunOutcome(key, status, attempt, _record(*failed) if status == DONE else None,
                      1 if failed else 0, 3.5, "host")


def test_store_commits_once_retries_a_crash_once_and_resumes(tmp_path: Path) -> None:
    c = campaign(tmp_path, "lhs", 6)
    runs = plan(c)
    rows = plan_rows(runs, {r.key: [] for r in runs})
    db = tmp_path / "campaign.sqlite"
    with CampaignStore(db) as store:
        store.save_plan(c.name, plan_digest(runs), rows)
        assert store.commit(_outcome(runs[0].key, DONE, 1)) is True
        assert store.commit(_outcome(runs[1].key, CRASHED, 1)) is False  # retried
        assert store.commit(_outcome(runs[2].key, CRASHED, 1)) is False
        assert store.commit(_outcome(runs[2].key, CRASHED, 2)) is True  # crashed twice: final
        assert store.commit(_outcome(runs[3].key, DONE, 1, "collision")) is True
    with CampaignStore(db) as store:  # a fresh process after a kill
        store.save_plan(c.name, plan_digest(runs), rows)  # same plan: accepted
        assert store.finished_keys() == {runs[0].key, runs[2].key, runs[3].key}
        assert store.crash_count(runs[1].key) == 1
        import sqlite3

        with pytest.raises(sqlite3.IntegrityError):  # a finished run cannot be recorded twice
            store.commit(_outcome(runs[0].key, DONE, 2))
        s = summarise(c.name, store.plan(), store.final_runs())
        assert s.counts == {PASS: 1, FAIL: 1, TIMING: 0, "crashed": 1}
        assert [f.key for f in s.failing] == [runs[3].key]
        assert s.failing[0].reproduce.startswith("hilbench run s.toml --seed 1")
        assert s.overhead["mean_s"] == pytest.approx(1.5)
        with pytest.raises(StoreMismatch, match="changed"):
            store.save_plan(c.name, "another-digest", rows)


def test_coverage_counts_planned_and_finished_per_cell(tmp_path: Path) -> None:
    c = campaign(tmp_path, "grid", 72)
    runs = plan(c)
    rows = plan_rows(runs, {r.key: [] for r in runs})
    finished = [FinalRun(r.key, DONE, 1, _record(), {}) for r in runs[:10]]
    s = summarise(c.name, rows, finished)
    assert sum(cell.planned for cell in s.coverage) == 72
    assert sum(cell.finished for cell in s.coverage) == 10
    assert {cell.fault for cell in s.coverage} == {"none", "world_popup", "sonar_off"}
    assert len(s.coverage) == 3 * 2 * 2


@pytest.mark.parametrize("launcher", ["exec", "fork"])
def test_a_run_that_crashes_the_bench_is_a_crashed_outcome(tmp_path: Path,
                                                           launcher: str) -> None:
    # A scenario the bench cannot load: `hilbench run` exits 2 and writes no record.
    task = RunTask(key="bad", run_dir=str(tmp_path / "bad"), scenario_toml="duration = -1\n",
                   seed=0, launcher=launcher)
    out = execute_run(task)
    assert out.status == CRASHED and out.record is None and out.returncode == 2
    assert "BENCH_CRASHED" in out.error and "duration" in out.error


@pytest.mark.parametrize("launcher", ["exec", "fork"])
def test_a_run_over_its_timeout_is_killed_and_crashed(tmp_path: Path, launcher: str) -> None:
    scenario = (SCENARIOS_DIR / "basic" / "open_space.toml").read_text()
    task = RunTask(key="slow", run_dir=str(tmp_path / "slow"), scenario_toml=scenario,
                   seed=0, timeout_s=1.0, launcher=launcher)
    out = execute_run(task)
    assert out.status == CRASHED and out.error.startswith("TIMEOUT")
    assert out.returncode is not None  # the run process was reaped, not left behind


def test_an_external_controller_is_refused_for_a_campaign(tmp_path: Path, capsys) -> None:
    from hilbench.cli import main

    good = write(tmp_path, BASE % ("lhs", 5))
    assert main(["campaign", str(good), "--plan"]) == 0
    capsys.readouterr()
    assert main(["campaign", str(good), "--controller", "external", "--plan"]) == 2
    assert "--controller external" in capsys.readouterr().err
    in_file = tmp_path / "external.toml"
    in_file.write_text(good.read_text().replace("[run]", '[run]\ncontroller = "external"'))
    assert main(["campaign", str(in_file), "--plan"]) == 2
    assert "run.controller" in capsys.readouterr().err


def test_cli_bad_file_exits_2_naming_the_field(tmp_path: Path, capsys) -> None:
    from hilbench.cli import main

    bad = write(tmp_path, BASE % ("sobol", 5))
    assert main(["campaign", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "design.type" in capsys.readouterr().err
    assert main(["campaign", str(tmp_path / "missing.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_cli_plan_lists_every_run(tmp_path: Path, capsys) -> None:
    from hilbench.cli import main

    path = write(tmp_path, BASE % ("lhs", 9))
    assert main(["campaign", str(path), "--plan"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == "9 runs (lhs design, budget 9)"
    assert [line.split("\t")[0] for line in out[:-1]] == [r.key for r in plan(load_campaign(path))]


def test_cli_refuses_to_mix_campaigns_in_one_folder(tmp_path: Path, capsys) -> None:
    from hilbench.cli import main

    c = campaign(tmp_path, "lhs", 4)
    runs = plan(c)
    out = tmp_path / "o"
    with CampaignStore(out / "campaign.sqlite") as store:
        store.save_plan(c.name, plan_digest(runs), plan_rows(runs, {r.key: [] for r in runs}))
        store.commit(_outcome(runs[0].key, DONE, 1))
    path = write(tmp_path, BASE % ("lhs", 4))
    assert main(["campaign", str(path), "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    changed = write(tmp_path, BASE % ("lhs", 5), "changed.toml")
    assert main(["campaign", str(changed), "--out", str(out), "--resume"]) == 2
    assert "campaign file changed" in capsys.readouterr().err
    # --summary-only reads what the store holds without running anything.
    assert main(["campaign", str(path), "--out", str(out), "--summary-only"]) == 1
    assert (out / "campaign.html").exists() and (out / "summary.json").exists()


def test_fault_parameters_are_factors_too(tmp_path: Path) -> None:
    c = campaign(tmp_path, "grid", 72)
    runs = plan(c)
    rows = plan_rows(runs, {r.key: [] for r in runs})
    # Every pop-up right under the nose fails; nothing else does.
    finished = [FinalRun(r.key, DONE, 1,
                         _record("collision") if r.fault and r.fault.get("ahead") == 0.15
                         else _record(), {}) for r in runs]
    s = summarise(c.name, rows, finished)
    ahead = {r.level: r for r in s.rates if r.factor == "world_popup.ahead"}
    assert set(ahead) == {"0.15", "1.5"}
    assert ahead["0.15"].rate == 1.0 and ahead["1.5"].rate == 0.0
    assert ahead["0.15"].ci_low > 0.7  # 16 of 16: the interval is well away from 0
    duration = {r.level for r in s.rates if r.factor == "sonar_off.duration"}
    assert duration == {"[0.25, 0.5)", "[0.75, 1]"}  # grid of 2: the two ends of the range


def test_a_missing_controller_is_refused_at_load(tmp_path: Path) -> None:
    text = (BASE % ("lhs", 4)).replace("[run]\n", '[run]\ncontroller = "/no/such/dut {can}"\n')
    with pytest.raises(CampaignError, match="not found") as err:
        load_campaign(write(tmp_path, text))
    assert err.value.field == "run.controller"


def test_engine_retries_a_crash_once_then_records_it_crashed(tmp_path: Path) -> None:
    from hilbench.campaign.engine import run_campaign

    # Runs that overstay their timeout are killed: a bench crash, every attempt.
    text = (BASE % ("lhs", 2)).replace("[run]\n", "[run]\ntimeout_s = 0.5\n")
    c = load_campaign(write(tmp_path, text))
    seen: list[tuple[str, int, bool]] = []
    result = run_campaign(c, tmp_path / "out", workers=2,
                          on_outcome=lambda o, final, done, n: seen.append(
                              (o.key, o.attempt, final)))
    assert result.planned == result.finished == 2 and result.ran == 4
    keys = [r.key for r in plan(c)]
    assert sorted(seen) == sorted([(k, 1, False) for k in keys] + [(k, 2, True) for k in keys])
    with CampaignStore(tmp_path / "out" / "campaign.sqlite") as store:
        final = store.final_runs()
        assert [(r.status, r.attempts) for r in final] == [(CRASHED, 2), (CRASHED, 2)]
        assert all(r.outcome["error"].startswith("TIMEOUT") for r in final)
        s = summarise(c.name, store.plan(), final)
    assert s.counts["crashed"] == 2 and len(s.crashed) == 2
    again = run_campaign(c, tmp_path / "out", workers=2)  # resume: nothing left to do
    assert again.ran == 0 and again.already_done == 2


def test_the_shipped_campaigns_load_and_plan() -> None:
    folder = CAMPAIGNS_DIR
    files = sorted(folder.glob("*.toml"))
    assert files
    for f in files:
        c = load_campaign(f)
        runs = plan(c)
        assert 0 < len(runs) <= c.budget
        assert c.duration is not None and c.duration <= 4  # short runs: CI stays fast
