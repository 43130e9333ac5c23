"""`hilbench perf`: bad options are refused with the option named (exit 2); perf vcan
measures both CAN backends where the kernel has CAN."""

from __future__ import annotations

import subprocess
import sys

import pytest
from support import REPO_ROOT, hilbench

from hilbench.emulation import emulated_cpu


@pytest.mark.parametrize("value", ["0", "-3", "two"])
def test_repeat_must_be_a_whole_number_of_at_least_one(value: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "hilbench", "perf", "lockstep", "--repeat", value],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert f"--repeat {value!r}: give a whole number >= 1" in proc.stderr


@pytest.mark.kernel_can
def test_perf_vcan_measures_both_backends_in_one_call() -> None:
    proc = hilbench("perf", "vcan", "--seconds", "0.2", cwd=REPO_ROOT)
    print(proc.stdout)  # the figures, kept in the (guest's) test report
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "userspace SocketCAN" in out and "kernel vcan (a private network namespace)" in out
    assert out.count("flood throughput") == 2 and "not measured" not in out
    if emulated_cpu():
        assert out.count("[emulated guest: ") == 2
