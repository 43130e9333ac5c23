"""Fisher's exact test written once (hilbench.compare.stats) against SciPy's, and the
threshold settings (defaults, TOML file, command line) with their error messages."""

from __future__ import annotations

import itertools
import random
from pathlib import Path

import pytest
from scipy.stats import fisher_exact as scipy_fisher

from hilbench.compare.metrics import (
    DEFAULT_METRICS,
    SettingsError,
    judge_change,
    load_settings,
)
from hilbench.compare.stats import fisher_exact, wilson


def test_fisher_matches_scipy_on_every_small_table() -> None:
    for a, b, c, d in itertools.product(range(5), repeat=4):
        ours = fisher_exact(a, b, c, d)
        theirs = scipy_fisher([[a, b], [c, d]]).pvalue
        assert ours == pytest.approx(theirs, rel=1e-9, abs=1e-12), (a, b, c, d)


def test_fisher_matches_scipy_on_campaign_sized_tables() -> None:
    rng = random.Random(3)
    for _ in range(400):
        n1, n2 = rng.randint(1, 600), rng.randint(1, 600)
        a, c = rng.randint(0, n1), rng.randint(0, n2)
        ours = fisher_exact(a, n1 - a, c, n2 - c)
        theirs = scipy_fisher([[a, n1 - a], [c, n2 - c]]).pvalue
        assert ours == pytest.approx(theirs, rel=1e-8, abs=1e-300), (a, n1, c, n2)


def test_fisher_edge_cases() -> None:
    assert fisher_exact(0, 0, 0, 0) == 1.0
    assert fisher_exact(0, 10, 0, 10) == 1.0  # nothing failed anywhere
    assert fisher_exact(3, 0, 0, 3) == pytest.approx(0.1)  # 3/3 against 0/3
    with pytest.raises(ValueError):
        fisher_exact(-1, 1, 1, 1)


def test_wilson_interval_is_the_campaign_summary_one() -> None:
    lo, hi = wilson(0, 6)
    assert lo == pytest.approx(0.0, abs=1e-12) and hi == pytest.approx(0.3903, abs=1e-4)


# --- settings ---------------------------------------------------------------------------

def test_defaults_run_with_no_file() -> None:
    s = load_settings()
    assert s.alpha == 0.05 and s.source == "defaults"
    assert s.metric("min_clearance_m").threshold == 0.02
    assert not any(m.gate for m in s.metrics)


def test_file_then_command_line(tmp_path: Path) -> None:
    f = tmp_path / "compare.toml"
    f.write_text('alpha = 0.01\n[metrics.min_clearance_m]\nthreshold = 0.05\ngate = true\n'
                 '[metrics.commands_altered]\nworse = "higher"\n')
    s = load_settings(f, ["min_clearance_m=0.08"], ["completion_s"], None)
    assert s.alpha == 0.01
    assert s.metric("min_clearance_m").threshold == 0.08  # the command line wins
    assert s.metric("min_clearance_m").gate and s.metric("completion_s").gate
    assert s.metric("commands_altered").worse == "higher"
    assert str(f) in s.source and "--threshold min_clearance_m=0.08" in s.source


@pytest.mark.parametrize(("text", "message"), [
    ("[metrics.min_clearence_m]\nthreshold = 1\n", r"metrics.min_clearence_m: unknown metric"),
    ("[metrics.min_clearance_m]\nthreshold = -1\n", r"metrics.min_clearance_m.threshold: must be"
                                                    r" >= 0"),
    ("[metrics.min_clearance_m]\nworse = \"down\"\n", r"worse: must be one of lower"),
    ("[metrics.min_clearance_m]\ngate = 1\n", r"gate: must be true or false"),
    ("[metrics.min_clearance_m]\nlimit = 1\n", r"limit: unknown key"),
    ("alpha = 2\n", r"alpha: must be between 0 and 1"),
    ("beta = 2\n", r"beta: unknown key"),
    ("alpha = \n", r"not valid TOML"),
])
def test_bad_files_name_the_file_and_field(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "t.toml"
    f.write_text(text)
    with pytest.raises(SettingsError, match=message) as info:
        load_settings(f)
    assert str(f) in str(info.value)


def test_bad_command_line_options() -> None:
    with pytest.raises(SettingsError, match="give NAME=VALUE"):
        load_settings(None, ["clearance=0.1"])
    with pytest.raises(SettingsError, match="'x' is not a number"):
        load_settings(None, ["min_clearance_m=x"])
    with pytest.raises(SettingsError, match="--gate speed: unknown metric"):
        load_settings(None, [], ["speed"])
    with pytest.raises(SettingsError, match="no such threshold file"):
        load_settings(Path("/nonexistent/compare.toml"))


def test_changes_are_judged_by_threshold_and_direction() -> None:
    clearance = next(m for m in DEFAULT_METRICS if m.name == "min_clearance_m")
    assert judge_change(clearance, 0.50, 0.49).flag == ""  # within 2 cm: noise
    assert judge_change(clearance, 0.50, 0.48).flag == ""  # exactly the threshold: noise
    worse = judge_change(clearance, 0.50, 0.30)
    assert worse.flag == "worse" and worse.delta == pytest.approx(-0.2) and not worse.gated
    assert judge_change(clearance, 0.30, 0.50).flag == "better"
    assert judge_change(clearance, None, 0.5).flag == ""
    assistance = next(m for m in DEFAULT_METRICS if m.name == "lateral_assist_s")
    assert judge_change(assistance, 4.0, 6.0).flag == "changed"
    gated = judge_change(load_settings(None, [], ["min_clearance_m"]).metric(
        "min_clearance_m"), 0.5, 0.3)
    assert gated.gated
