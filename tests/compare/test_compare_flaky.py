"""Flaky or broken, with real-time repeats of one build (few and short) and lockstep.

Builds: the reference controller; the same binary with `--d-stop 0.3` (stops too close:
broken, every run); and a flaky build -- a start script that runs the reference binary,
with `--d-stop 0.3` on every second start, as a build with a race would behave. Its
verdicts differ between two real-time runs of the same case: flaky, never a regression.
The same script in lockstep, where runs are exact, is never flaky: its flip is reported.
"""

from __future__ import annotations

import json
import stat
import subprocess
from pathlib import Path

import pytest
from support import hilbench

from hilbench.resources import REFERENCE_CONTROLLER_PATH

pytestmark = pytest.mark.slow

WIRING = " --can {can} --ultrasonic {ultrasonic} --baud {baud}"
# The chair drives at a cylinder for 8 s: the reference stays ~0.58 m away, the build that
# stops too close gets within ~0.43 m; the limit sits between with 7 cm either side.
SCENARIO = """\
description = "cylinder 1.8 m ahead, driving at it"
duration = 8
[chair]
x = 0.0
y = 0.0
heading_deg = 0.0
[world]
obstacles = [{ type = "circle", name = "cylinder", x = 1.8, y = 0.0, radius = 0.25 }]
[driver]
model = "keypress"
timeline = [{ t = 0.0, keys = "" }, { t = 0.5, keys = "up" }]
[expect]
collision = false
min_clearance = 0.5
"""
FLAKY_SCRIPT = """\
#!/bin/sh
# Every second start of this build stops too close: a flaky build.
count="$0.count"
n=$(cat "$count" 2>/dev/null || echo 0)
echo $((n + 1)) > "$count"
if [ $((n % 2)) -eq 1 ]; then exec {binary} "$@" --d-stop 0.3; fi
exec {binary} "$@"
"""


def _flaky_build(folder: Path) -> str:
    script = folder / "flaky-dut.sh"
    script.write_text(FLAKY_SCRIPT.format(binary=REFERENCE_CONTROLLER_PATH))
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return f"{script}{WIRING}"


@pytest.fixture(scope="module")
def runs(bench_built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Real-time: reference x2, flaky x2, too-close x2 (in the order the history adds
    them); lockstep: the flaky build x2.

    A real-time run that does not do what its build does (on a loaded machine a starved DUT
    can fail where it would pass) is run once more, as `--repeat-degraded` does for runs
    that fell behind; the flaky build's start count is put back first, so its second start
    still stops too close. test_the_builds_did_what_they_should checks the outcome.
    """
    root = tmp_path_factory.mktemp("flaky")
    scenario = root / "near.toml"
    scenario.write_text(SCENARIO)
    reference = f"{REFERENCE_CONTROLLER_PATH}{WIRING}"
    flaky = _flaky_build(root)
    (root / "lockstep").mkdir()
    flaky_lockstep = _flaky_build(root / "lockstep")
    close = reference + " --d-stop 0.3"
    # (name, controller, clock, whether it should pass)
    plan = [("ref1", reference, "realtime", True), ("flaky1", flaky, "realtime", True),
            ("flaky2", flaky, "realtime", False), ("close1", close, "realtime", False),
            ("ref2", reference, "realtime", True), ("close2", close, "realtime", False),
            ("lock1", flaky_lockstep, "lockstep", True),
            ("lock2", flaky_lockstep, "lockstep", False)]
    out = {}
    for name, controller, clock, should_pass in plan:
        counter = Path(controller.split(" ")[0] + ".count")
        start = counter.read_text() if counter.exists() else None
        for attempt in range(2):
            if attempt and start is not None:
                counter.write_text(start)
            done = hilbench("run", str(scenario), "--out", str(root / name), "--controller",
                            controller, "--clock", clock, "--repeat-degraded", "2",
                            timeout=300)
            assert done.returncode in (0, 1), done.stderr
            if (done.returncode == 0) == should_pass or clock == "lockstep":
                break
        out[name] = root / name
    return out


def _record(folder: Path) -> dict:
    return json.loads((folder / "results.json").read_text())["runs"][0]


def _compare(a: Path, b: Path, out: Path, *extra: str) -> tuple[subprocess.CompletedProcess,
                                                                 dict]:
    done = hilbench("compare", str(a), str(b), "--out", str(out), *extra, timeout=120)
    doc = json.loads((out / "compare.json").read_text()) if done.returncode != 2 else {}
    return done, doc


def test_the_builds_did_what_they_should(runs: dict[str, Path]) -> None:
    # Otherwise the rest proves nothing: the flip must be the build's, not the bench's.
    for name in runs:
        assert not _record(runs[name])["timing"]["degraded"], name
    assert _record(runs["ref1"])["passed"] and _record(runs["ref2"])["passed"]
    assert not _record(runs["close1"])["passed"] and not _record(runs["close2"])["passed"]
    assert {_record(runs["flaky1"])["passed"], _record(runs["flaky2"])["passed"]} == {True,
                                                                                      False}


def test_one_build_that_agrees_with_itself_in_real_time(runs, tmp_path: Path) -> None:
    done, doc = _compare(runs["ref1"], runs["ref2"], tmp_path)
    assert done.returncode == 0, done.stderr
    case = doc["cases"][0]
    assert doc["same_build"] and case["status"] == "unchanged"
    assert case["flaky_cand"] == {"runs": 2, "failed": 0}


def test_a_flip_of_one_build_in_real_time_is_flaky_not_a_regression(runs, tmp_path) -> None:
    first, second = ("flaky1", "flaky2") if _record(runs["flaky1"])["passed"] else (
        "flaky2", "flaky1")
    done, doc = _compare(runs[first], runs[second], tmp_path)  # pass, then fail
    assert done.returncode == 0, done.stderr
    case = doc["cases"][0]
    assert case["status"] == "flaky"
    assert "failed 1 of 2 real-time runs" in case["why"]
    assert "FLAKY near seed 0" in done.stderr and "REGRESSED" not in done.stderr
    junit = (tmp_path / "compare-junit.xml").read_text()
    assert "<skipped" in junit and "<failure" not in junit
    assert 'id="flaky-table"' in (tmp_path / "compare.html").read_text()


def test_the_history_tells_flaky_from_broken(runs, tmp_path: Path) -> None:
    db = tmp_path / "h.sqlite"
    for day, name in enumerate(("ref1", "flaky1", "flaky2", "close1", "ref2", "close2"), 1):
        done = hilbench("history", "add", str(runs[name]), "--db", str(db), "--time",
                        f"2025-04-0{day}T02:00", timeout=60)
        assert done.returncode == 0, done.stderr
    # A failing night of the flaky build is flaky with its other night in the history ...
    failing = "flaky1" if not _record(runs["flaky1"])["passed"] else "flaky2"
    done, doc = _compare(runs["ref2"], runs[failing], tmp_path / "a", "--history", str(db))
    assert done.returncode == 0, done.stderr
    assert doc["cases"][0]["status"] == "flaky"
    assert doc["cases"][0]["flaky_cand"] == {"runs": 2, "failed": 1}
    # ... without it, the same comparison is a regression.
    done, doc = _compare(runs["ref2"], runs[failing], tmp_path / "b")
    assert done.returncode == 1 and doc["cases"][0]["status"] == "regressed"
    # The build that stops too close failed every time: broken, a regression.
    done, doc = _compare(runs["ref2"], runs["close2"], tmp_path / "c", "--history", str(db))
    assert done.returncode == 1
    assert doc["cases"][0]["status"] == "regressed"
    assert doc["cases"][0]["flaky_cand"] == {"runs": 2, "failed": 2}
    # The history page: the flaky build listed as flaky, its flips never as changes.
    done = hilbench("history", "show", "--db", str(db), "--out", str(tmp_path / "page"),
                    timeout=60)
    assert done.returncode == 0, done.stderr
    flaky = [line for line in done.stderr.splitlines() if line.startswith("FLAKY")]
    changed = [line for line in done.stderr.splitlines() if line.startswith("CHANGED")]
    assert len(flaky) == 1 and "flaky-dut.sh" in flaky[0] and "failed 1 of 2" in flaky[0]
    assert changed and not any("flaky-dut.sh" in line for line in changed)
    assert any("fail -> pass" in line for line in changed)  # close1 -> ref2
    assert any("pass -> fail" in line for line in changed)  # ref2 -> close2
    assert 'id="flaky-table"' in (tmp_path / "page" / "history.html").read_text()


def test_a_flip_in_lockstep_is_never_flaky(runs, tmp_path: Path) -> None:
    assert _record(runs["lock1"])["passed"] and not _record(runs["lock2"])["passed"]
    done, doc = _compare(runs["lock1"], runs["lock2"], tmp_path)
    assert done.returncode == 1
    case = doc["cases"][0]
    assert case["status"] == "regressed" and "same build in lockstep" in case["why"]


def test_runs_of_different_clocks_are_not_compared(runs, tmp_path: Path) -> None:
    done, _ = _compare(runs["ref1"], runs["lock1"], tmp_path)
    assert done.returncode == 2
    assert "realtime" in done.stderr and "lockstep" in done.stderr
