"""`hilbench compare` and `hilbench history` on real builds, in lockstep (exact and fast).

The safety suite run three times: by the reference controller (BASE), by the same binary
with `--d-stop 0.3` (a build that stops too close: CAND), and by the reference again
(BASE2). The longitudinal cases (ahead, behind) regress and the lateral ones do not; the
reference against itself regresses nothing; each regression's command reproduces it.
"""

from __future__ import annotations

import json
import shlex
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from support import HILBENCH, hilbench

from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.reports.headless import check_page, find_chromium

pytestmark = pytest.mark.slow

STOPS_TOO_CLOSE = REFERENCE_DUT + " --d-stop 0.3"
LONGITUDINAL = {"ahead", "behind"}
LATERAL = {"front_left", "front_right", "rear_left", "rear_right"}


@pytest.fixture(scope="module")
def suites(bench_built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The three safety-suite folders, run side by side (lockstep runs share cores well)."""
    root = tmp_path_factory.mktemp("suites")
    builds = {"base": REFERENCE_DUT, "cand": STOPS_TOO_CLOSE, "base2": REFERENCE_DUT}
    procs = {name: subprocess.Popen([*HILBENCH, "run", "safety", "--clock", "lockstep",
                                     "--out", str(root / name), "--controller", controller],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for name, controller in builds.items()}
    for proc in procs.values():
        out, _ = proc.communicate(timeout=600)
        assert proc.returncode in (0, 1), out
    return {name: root / name for name in builds}


def _compare(a: Path, b: Path, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return hilbench("compare", str(a), str(b), "--out", str(out), *extra, timeout=120)


@pytest.fixture(scope="module")
def regression(suites: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
               ) -> tuple[subprocess.CompletedProcess[str], Path]:
    out = tmp_path_factory.mktemp("cmp")
    return _compare(suites["base"], suites["cand"], out), out


def test_longitudinal_cases_regress_and_lateral_ones_do_not(regression) -> None:
    done, out = regression
    assert done.returncode == 1, done.stderr
    doc = json.loads((out / "compare.json").read_text())
    status = {c["case"]["scenario"]: c["status"] for c in doc["cases"]}
    assert {s for s, st in status.items() if st == "regressed"} == LONGITUDINAL
    assert {s for s, st in status.items() if st == "unchanged"} == LATERAL
    # Regressions first: pass to fail, with what failed and both clearances.
    first = doc["cases"][0]
    assert first["status"] == "regressed" and first["why"].startswith("pass to fail")
    assert {"min_clearance", "stop_clearance"} <= set(first["newly_failing"])
    clearance = next(m for m in first["metrics"] if m["name"] == "min_clearance_m")
    assert clearance["flag"] == "worse" and clearance["delta"] < -0.15
    # The lateral cases come closer too (the whole ramp moved) but pass: flagged, not failed.
    lateral = [c for c in doc["cases"] if c["case"]["scenario"] in LATERAL]
    assert all(any(m["flag"] == "worse" for m in c["metrics"]) for c in lateral)
    assert not doc["same_build"]
    assert doc["base"]["builds"][0]["binary_sha256"] == doc["cand"]["builds"][0]["binary_sha256"]
    assert "REGRESSED ahead seed 0" in done.stderr


def test_each_regression_names_the_command_that_reproduces_it_on_each_build(
        regression, tmp_path: Path) -> None:
    done, out = regression
    doc = json.loads((out / "compare.json").read_text())
    ahead = next(c for c in doc["cases"] if c["case"]["scenario"] == "ahead")
    assert "--d-stop 0.3" in ahead["reproduce_cand"]
    assert "--d-stop" not in ahead["reproduce_base"]
    assert ahead["reproduce_cand"] in done.stderr
    # The command really reproduces it: the same minimum clearance, to the micrometre.
    argv = shlex.split(ahead["reproduce_cand"])
    assert argv[:2] == ["hilbench", "run"]
    rerun = hilbench(*argv[1:], "--out", str(tmp_path / "again"), timeout=300)
    assert rerun.returncode == 1
    again = json.loads((tmp_path / "again" / "results.json").read_text())["runs"][0]
    cand = next(m for m in ahead["metrics"] if m["name"] == "min_clearance_m")["cand"]
    assert again["metrics"]["min_clearance_m"] == cand


def test_junit_has_one_test_case_per_compared_case(regression) -> None:
    _, out = regression
    root = ET.parse(out / "compare-junit.xml").getroot()
    cases = root.findall(".//testcase")
    assert len(cases) == 6
    failed = {c.get("name") for c in cases if c.find("failure") is not None}
    assert failed == {"ahead[seed=0]", "behind[seed=0]"}
    text = next(c for c in cases if c.get("name") == "ahead[seed=0]").find("failure").text
    assert "reproduce on BASE: hilbench run" in text and "--d-stop 0.3" in text
    assert root.get("failures") == "2"


def test_a_build_against_itself_in_lockstep_regresses_nothing(suites, tmp_path: Path) -> None:
    done = _compare(suites["base"], suites["base2"], tmp_path)
    assert done.returncode == 0, done.stderr
    doc = json.loads((tmp_path / "compare.json").read_text())
    assert doc["same_build"]
    assert [c["status"] for c in doc["cases"]] == ["unchanged"] * 6
    # Lockstep runs are exact: every metric identical, not merely within the thresholds.
    assert all(m["delta"] in (0, None) for c in doc["cases"] for m in c["metrics"])


def test_gated_thresholds_turn_metric_changes_into_regressions(suites, tmp_path: Path) -> None:
    # Gate the minimum clearance at 5 cm: the rear cases (11 cm closer) regress, the front
    # ones (2.6 and 4.5 cm) do not.
    done = _compare(suites["base"], suites["cand"], tmp_path, "--gate", "min_clearance_m",
                    "--threshold", "min_clearance_m=0.05")
    assert done.returncode == 1
    doc = json.loads((tmp_path / "compare.json").read_text())
    status = {c["case"]["scenario"]: (c["status"], c["why"]) for c in doc["cases"]}
    assert status["rear_left"][0] == status["rear_right"][0] == "regressed"
    assert "minimum clearance" in status["rear_left"][1] and "gate" in status["rear_left"][1]
    assert status["front_left"][0] == status["front_right"][0] == "unchanged"
    toml = tmp_path / "t.toml"
    toml.write_text("[metrics.min_clearance_m]\nthreshold = 0.5\ngate = true\n")
    done = _compare(suites["base"], suites["cand"], tmp_path / "2", "--config", str(toml))
    doc = json.loads((tmp_path / "2" / "compare.json").read_text())
    assert [c["case"]["scenario"] for c in doc["cases"] if c["status"] == "regressed"] == [
        "ahead", "behind"]


def test_folders_of_different_plans_exit_2_and_say_why(suites, tmp_path: Path) -> None:
    # Two real folders with no case in common: the longitudinal half of BASE and the lateral
    # half of CAND.
    halves = {}
    for name, keep in (("base", LONGITUDINAL), ("cand", LATERAL)):
        folder = tmp_path / name
        folder.mkdir()
        doc = json.loads((suites[name] / "results.json").read_text())
        doc["runs"] = [r for r in doc["runs"] if r["scenario"] in keep]
        (folder / "results.json").write_text(json.dumps(doc))
        halves[name] = folder
    done = _compare(halves["base"], halves["cand"], tmp_path / "out")
    assert done.returncode == 2
    assert "not two builds on one plan: no case in common" in done.stderr
    assert "ahead seed 0" in done.stderr and "front_left seed 0" in done.stderr
    assert "Traceback" not in done.stderr
    done = _compare(suites["base"], tmp_path / "nothing-here", tmp_path / "out")
    assert done.returncode == 2 and "CAND:" in done.stderr and "no such folder" in done.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[metrics.speed]\n")
    done = _compare(suites["base"], suites["cand"], tmp_path / "out", "--config", str(bad))
    assert done.returncode == 2 and "metrics.speed: unknown metric" in done.stderr


@pytest.mark.skipif(find_chromium() is None, reason="no Chromium (scripts/setup.sh installs it)")
def test_compare_page_loads_cleanly_and_draws_its_charts(regression) -> None:
    _, out = regression
    page = out / "compare.html"
    html = page.read_text()
    assert "<script" not in html and "src=" not in html
    regressions = html[html.index('id="regressions-table"'):]
    regressions = regressions[:regressions.index("</table>")]
    assert regressions.count('<tr class="regressed">') == 2
    assert "--d-stop 0.3" in regressions
    shot = out / "compare.png"
    check = check_page(page, screenshot=shot)
    assert check.console_errors == [] and check.resources == []
    charts = {s["id"]: s for s in check.svgs}
    assert {"factor-intervals", "metric-min_clearance_m", "metric-stop_clearance_m"} <= set(
        charts)
    for s in charts.values():
        assert s["w"] > 100 and s["h"] > 50, s
    assert charts["metric-min_clearance_m"]["drawn"] == 6  # one line per case that moved
    assert shot.stat().st_size > 20_000


# --- history ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def history(suites: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("history") / "history.sqlite"
    for day, name in enumerate(("base", "cand", "base2"), 1):
        done = hilbench("history", "add", str(suites[name]), "--db", str(db), "--time",
                        f"2025-03-0{day}T02:00", timeout=60)
        assert done.returncode == 0, done.stderr
        assert "suite safety" in done.stderr
    return db


def test_history_keeps_each_night_with_its_build(history: Path, suites) -> None:
    import sqlite3

    db = sqlite3.connect(history)
    builds = db.execute("SELECT name, binary_sha256, options FROM builds ORDER BY id").fetchall()
    assert len(builds) == 2  # the reference (twice) and the one that stops too close
    assert builds[0][1] == builds[1][1] and "--d-stop 0.3" in builds[1][2]
    assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 18
    again = hilbench("history", "add", str(suites["cand"]), "--db", str(history), timeout=60)
    assert again.returncode == 2 and "already in" in again.stderr


def test_history_show_lists_the_cases_that_changed(history: Path, tmp_path: Path) -> None:
    done = hilbench("history", "show", "--db", str(history), "--out", str(tmp_path), timeout=60)
    assert done.returncode == 0, done.stderr
    changed = [line for line in done.stderr.splitlines() if line.startswith("CHANGED")]
    # ahead and behind: pass -> fail with the new build, fail -> pass with the reference.
    assert len(changed) == 4
    assert any("ahead seed 0: pass -> fail" in line and "--d-stop 0.3" in line
               for line in changed)
    assert "0 flaky" in done.stderr  # lockstep: never flaky
    html = (tmp_path / "history.html").read_text()
    assert html.count('id="case-') >= 6
    if find_chromium() is not None:
        check = check_page(tmp_path / "history.html")
        assert check.console_errors == [] and check.resources == []
        strips = [s for s in check.svgs if s["cls"] == "strip"]
        charts = [s for s in check.svgs if s["cls"] == "chart"]
        assert len(strips) == 6 and all(s["w"] > 100 for s in strips)
        assert charts and all(s["drawn"] >= 1 for s in charts)


def test_last_good_is_the_latest_night_without_failures(history: Path, suites,
                                                        tmp_path: Path) -> None:
    done = hilbench("history", "last-good", "--db", str(history), timeout=60)
    assert done.returncode == 0
    assert done.stdout.strip() == str(suites["base2"].resolve())
    moved = tmp_path / "moved"
    shutil.copytree(suites["base2"], moved)
    shutil.rmtree(suites["base2"])
    try:
        done = hilbench("history", "last-good", "--db", str(history), timeout=60)
        assert done.stdout.strip() == str(suites["base"].resolve())  # base2 is gone
    finally:
        shutil.copytree(moved, suites["base2"])
    missing = hilbench("history", "show", "--db", str(tmp_path / "none.sqlite"), timeout=60)
    assert missing.returncode == 2 and "no history database" in missing.stderr
