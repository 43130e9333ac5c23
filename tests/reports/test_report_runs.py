"""Checks of the recorded runs the report, recording and replay tests share."""

from __future__ import annotations

from pathlib import Path

import pytest
from recorded_runs import records


@pytest.mark.slow
def test_the_recorded_runs_are_what_the_other_tests_assume(runs_out: Path) -> None:
    runs = records(runs_out)
    crash = {v["name"]: v for v in runs["crash"]["verdicts"]}
    assert not crash["collision"]["passed"]
    assert crash["collision"]["data"]["outline"] is not None
    slalom = runs["slalom"]
    assert {v["name"]: v["passed"] for v in slalom["verdicts"]}["collision"]
    assert slalom["metrics"]["path_length_m"] > 3.0
    assert slalom["metrics"]["lateral_assist_s"] + slalom["metrics"]["longitudinal_assist_s"] > 0
