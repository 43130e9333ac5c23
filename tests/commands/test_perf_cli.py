"""`hilbench perf`: bad options are refused with the option named (exit 2)."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize("value", ["0", "-3", "two"])
def test_repeat_must_be_a_whole_number_of_at_least_one(value: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "hilbench", "perf", "lockstep", "--repeat", value],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert f"--repeat {value!r}: give a whole number >= 1" in proc.stderr
