"""`hilbench perf`: bad options are refused with the option named (exit 2); perf vcan
measures both CAN backends where the kernel has CAN; perf startup prints its figures."""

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


def test_soak_runs_and_prints_the_footprint(bench_built) -> None:
    """A short soak (the 30-minute figure is a benchmark, not a test): runs, and a table."""
    proc = subprocess.run([sys.executable, "-m", "hilbench", "perf", "soak", "--minutes", "0.1"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert any(line.split(" lockstep runs in ")[0].isdigit() for line in lines), proc.stdout
    for label in ("resident MiB", "open files", "threads", "child processes", "DUT cgroups"):
        row = next(line for line in lines if line.startswith(label)).split()
        # Nothing the runs started is still a child of the bench, nor a cgroup of it.
        if label in ("child processes", "DUT cgroups"):
            assert row[-3:-1] == ["0", "0"], row


@pytest.mark.parametrize("value", ["0", "-1", "99999"])
def test_soak_minutes_must_be_sensible(value: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "hilbench", "perf", "soak", "--minutes", value],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and f"--minutes {float(value):g}" in proc.stderr, proc.stderr


def test_perf_startup_prints_the_start_figures() -> None:
    proc = hilbench("perf", "startup", timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    for label in ("python -c pass", "hilbench --help ", "hilbench run --help",
                  "hilbench --help from source"):
        row = next(line for line in lines if line.startswith(label))
        assert float(row.split("best")[1].split()[0]) > 0, row
    assert any(line.startswith("bytecode up to date for ") for line in lines), proc.stdout
    parser = next(line for line in lines if line.startswith("building the parser imports"))
    assert int(parser.split()[4]) > 0 and "slowest: " in parser, parser


def test_startup_figure_of_perf_lockstep() -> None:
    from hilbench.perf.startup import help_s

    walls = help_s(2)
    assert len(walls) == 2 and all(0 < w < 60 for w in walls), walls


def test_campaign_scaling_figures_come_from_the_campaigns_own_store(bench_built,
                                                                    tmp_path) -> None:
    from hilbench.perf.lockstep import campaign_scaling

    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "src/hilbench/lockstep")], check=True)
    figures = campaign_scaling(tmp_path, seeds=1)
    assert set(figures) == {1, 2}
    for f in figures.values():
        # The first run finishes inside the command; two runs give one interval between them.
        assert 0 < f.first_s < f.wall_s and 0 < f.pace_s < f.wall_s, f
    assert len(list((tmp_path / "scaling-1-2" / "runs").glob("*/results.json"))) == 2
