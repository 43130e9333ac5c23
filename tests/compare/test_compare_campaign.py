"""`hilbench compare` on two campaign folders: one campaign file, two controller builds.

Lockstep campaigns of three seeds over a longitudinal case (a cylinder ahead) and a
lateral one (the safety suite's front-left cylinder), run by the reference controller
and by the same binary with `--d-stop 0.3`. The per-factor table tests each level's
failure rates with Fisher's exact test: 0 of 3 against 3 of 3 is p = 0.1, significant at
a level of 0.15 but not at the default 0.05.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from support import hilbench

from hilbench.nodes.dut import REFERENCE_DUT
from hilbench.resources import SCENARIOS_DIR

pytestmark = pytest.mark.slow

NEAR = """\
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


def _campaign(folder: Path, name: str, label: str, controller: str) -> Path:
    path = folder / f"{name}-{label}.toml"
    path.write_text(f'name = "{name}"\nscenarios = ["near.toml", '
                    f'"{SCENARIOS_DIR / "safety" / "front_left.toml"}"]\nseeds = [1, 2, 3]\n'
                    f'[run]\nduration = 8\nclock = "lockstep"\ncontroller = "{controller}"\n'
                    f'[design]\ntype = "grid"\nbudget = 6\nbaseline = true\n')
    return path


@pytest.fixture(scope="module")
def campaigns(bench_built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("campaigns")
    (root / "near.toml").write_text(NEAR)
    out = {}
    for label, controller in (("base", REFERENCE_DUT), ("cand", REFERENCE_DUT + " --d-stop 0.3")):
        done = hilbench("campaign", str(_campaign(root, "nightly", label, controller)), "--out",
                        str(root / label), "--workers", "2", "--minimise", "0", "--no-progress",
                        timeout=600)
        assert done.returncode in (0, 1), done.stderr
        out[label] = root / label
    return out


def test_campaigns_compare_case_by_case(campaigns: dict[str, Path], tmp_path: Path) -> None:
    done = hilbench("compare", str(campaigns["base"]), str(campaigns["cand"]), "--out",
                    str(tmp_path), timeout=120)
    assert done.returncode == 1, done.stderr
    doc = json.loads((tmp_path / "compare.json").read_text())
    regressed = sorted((c["case"]["scenario"], c["case"]["seed"]) for c in doc["cases"]
                       if c["status"] == "regressed")
    assert regressed == [("near", 1), ("near", 2), ("near", 3)]
    assert {c["status"] for c in doc["cases"] if c["case"]["scenario"] == "front_left"} == {
        "unchanged"}
    # The campaign's reproduce commands name the run's own scenario file and each build.
    near = doc["cases"][0]
    assert "runs/near-s" in near["reproduce_cand"] and "--d-stop 0.3" in near["reproduce_cand"]
    rows = {(f["factor"], f["level"]): f for f in doc["factors"]}
    near_row = rows[("scenario", "near")]
    assert (near_row["base_failed"], near_row["base_runs"]) == (0, 3)
    assert (near_row["cand_failed"], near_row["cand_runs"]) == (3, 3)
    assert near_row["p_value"] == pytest.approx(0.1)
    assert not near_row["significant"]  # not past the default level of 0.05
    assert rows[("scenario", "front_left")]["p_value"] == 1.0


def test_significance_is_judged_at_the_stated_level(campaigns, tmp_path: Path) -> None:
    done = hilbench("compare", str(campaigns["base"]), str(campaigns["cand"]), "--out",
                    str(tmp_path), "--alpha", "0.15", timeout=120)
    doc = json.loads((tmp_path / "compare.json").read_text())
    significant = {(f["factor"], f["level"]) for f in doc["factors"] if f["significant"]}
    assert ("scenario", "near") in significant
    assert ("scenario", "front_left") not in significant
    assert "SIGNIFICANT scenario = near" in done.stderr and "p = 0.1 < 0.15" in done.stderr
    html = (tmp_path / "compare.html").read_text()
    assert "significant: CAND fails more" in html


def test_campaigns_of_different_plans_or_kinds_exit_2(campaigns, tmp_path: Path) -> None:
    import shutil
    import sqlite3

    other = tmp_path / "other"
    shutil.copytree(campaigns["cand"], other)
    with sqlite3.connect(other / "campaign.sqlite") as db:
        db.execute("UPDATE meta SET v = 'weekly' WHERE k = 'name'")
    done = hilbench("compare", str(campaigns["base"]), str(other), "--out", str(tmp_path / "o"),
                    timeout=120)
    assert done.returncode == 2
    assert "campaign 'nightly'" in done.stderr and "'weekly'" in done.stderr
    with sqlite3.connect(other / "campaign.sqlite") as db:
        db.execute("UPDATE meta SET v = 'nightly' WHERE k = 'name'")
        db.execute("DELETE FROM runs WHERE key IN (SELECT key FROM plan WHERE idx = 0)")
        db.execute("DELETE FROM plan WHERE idx = 0")
    done = hilbench("compare", str(campaigns["base"]), str(other), "--out", str(tmp_path / "o"),
                    timeout=120)
    assert done.returncode == 2 and "1 planned only in BASE" in done.stderr
    run_folder = next((campaigns["cand"] / "runs").glob("near-*/"))
    done = hilbench("compare", str(campaigns["base"]), str(run_folder), "--out",
                    str(tmp_path / "o"), timeout=120)
    assert done.returncode == 2 and "compare two run folders or two campaign folders" in \
        done.stderr


def test_a_campaign_night_goes_into_the_history(campaigns, tmp_path: Path) -> None:
    db = tmp_path / "h.sqlite"
    for day, label in enumerate(("base", "cand"), 1):
        done = hilbench("history", "add", str(campaigns[label]), "--db", str(db), "--time",
                        f"2025-05-0{day}T03:00", timeout=60)
        assert done.returncode == 0, done.stderr
        assert "suite nightly" in done.stderr and "6 runs" in done.stderr
    done = hilbench("history", "show", "--db", str(db), "--out", str(tmp_path), "--suite",
                    "nightly", timeout=60)
    assert done.returncode == 0
    assert done.stderr.count("CHANGED near seed") == 3
    done = hilbench("history", "show", "--db", str(db), "--suite", "safety", timeout=60)
    assert done.returncode == 2 and "suites: nightly" in done.stderr
