"""`hilbench run --repeat-degraded`: a real-time run the bench marked TIMING_DEGRADED is
repeated, and results.json says what was discarded. The runs here are stand-ins: what is
under test is the command's bookkeeping (the real runs' degradation is the VM's doing)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hilbench import cli, runner
from hilbench.oracles import Verdict
from hilbench.scenario import BUILTIN_DIR

AHEAD = BUILTIN_DIR / "safety" / "ahead.toml"


def _result(run_id: str, degraded: bool) -> runner.RunResult:
    late = {"plant": {"p50_ms": 0.1, "p99_ms": 1.0, "max_ms": 75.0 if degraded else 2.0,
                      "count": 10}}
    verdicts = [Verdict("collision", True, "no collision")]
    if degraded:
        verdicts.append(Verdict("timing", False, "TIMING_DEGRADED: plant"))
    return runner.RunResult(scenario="ahead", scenario_path=str(AHEAD), seed=0, dut="x",
                            run_id=run_id, run_dir="/nonexistent", verdicts=verdicts,
                            metrics={}, timing={"clock": "realtime", "lateness_ms": late,
                                                "degraded": degraded},
                            wall_s=1.0, sim_s=1.0)


@pytest.fixture
def runs(monkeypatch: pytest.MonkeyPatch) -> list[bool]:
    """Each run_scenario call takes the next 'degraded?' from the list."""
    plan: list[bool] = []
    calls: list[int] = []

    def fake_run(scenario, opts, progress=None):
        degraded = plan[len(calls)]
        calls.append(1)
        return _result(f"attempt{len(calls)}", degraded)

    monkeypatch.setattr(runner, "run_scenario", fake_run)
    monkeypatch.setattr("hilbench.reports.outdir.finish_out_dir", lambda out, **_: None)
    return plan


def _record(out: Path) -> dict:
    (record,) = json.loads((out / "results.json").read_text())["runs"]
    return record


def test_a_degraded_run_is_repeated_and_the_discarded_attempt_recorded(runs, tmp_path) -> None:
    runs += [True, False]
    assert cli.main(["run", str(AHEAD), "--out", str(tmp_path)]) == 0
    record = _record(tmp_path)
    assert record["run_id"] == "attempt2" and record["passed"]
    (gone,) = record["degraded_attempts"]
    assert gone["run_id"] == "attempt1" and gone["max_ms"] == 75.0
    assert gone["verdicts"]["timing"] is False


def test_degraded_every_time_fails_after_n_repeats(runs, tmp_path) -> None:
    runs += [True, True, True]
    assert cli.main(["run", str(AHEAD), "--out", str(tmp_path), "--repeat-degraded", "2"]) == 1
    record = _record(tmp_path)
    assert record["run_id"] == "attempt3" and len(record["degraded_attempts"]) == 2


def test_zero_repeats_keeps_the_first_run(runs, tmp_path) -> None:
    runs += [True]
    assert cli.main(["run", str(AHEAD), "--out", str(tmp_path), "--repeat-degraded", "0"]) == 1
    assert "degraded_attempts" not in _record(tmp_path)


def test_negative_repeats_are_bad_input(tmp_path, capsys) -> None:
    assert cli.main(["run", str(AHEAD), "--out", str(tmp_path), "--repeat-degraded", "-1"]) == 2
    assert "--repeat-degraded" in capsys.readouterr().err


def test_a_split_run_is_not_repeated(runs, tmp_path) -> None:
    # Its remote nodes ended with the first attempt: a repeat would wait for them in vain.
    runs += [True]
    assert cli.main(["run", str(AHEAD), "--out", str(tmp_path), "--remote-node", "plant"]) == 1
    assert "degraded_attempts" not in _record(tmp_path)
