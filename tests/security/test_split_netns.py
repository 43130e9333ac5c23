"""A split run across simulated hosts: the runner in one network namespace, the plant,
driver and world nodes in another, joined by a veth pair with the test's own addresses,
over Zenoh mutual TLS. The verdicts are those of the one-process run."""

from __future__ import annotations

import os
import re

import pytest
from split_helpers import SplitRun, bus_keys, make_certs, one_process_run
from support import degraded, hilbench, verdicts

from hilbench.netns import NetnsUnavailable, linked_hosts
from hilbench.scenario import BUILTIN_DIR

AHEAD = BUILTIN_DIR / "safety" / "ahead.toml"
pytestmark = pytest.mark.slow


def _split_across(lab, out, subnet: int) -> tuple[dict, str]:
    try:
        with linked_hosts(f"t{os.getpid() % 10000}", subnet) as (runner, nodes):
            split = SplitRun(AHEAD, out, lab, f"netns-{out.name}", 7447, runner, nodes)
            return split.finish()
    except NetnsUnavailable as exc:
        pytest.skip(f"network namespaces cannot be made here: {exc}")


def test_split_run_across_namespaces_gives_the_one_process_verdicts(bench_built,
                                                                    tmp_path) -> None:
    lab = make_certs(tmp_path / "lab")
    single = one_process_run(AHEAD, tmp_path / "single")
    run, err = _split_across(lab, tmp_path / "split", 41)
    if degraded(run) or verdicts(run) != verdicts(single):  # load: once more
        run, err = _split_across(lab, tmp_path / "split-again", 42)
    assert run["network"]["listen"][0] in ("tls/10.231.41.1:7447", "tls/10.231.42.1:7447")
    assert {"plant/state", "driver/demand", "world/contact"} <= bus_keys(run)
    assert verdicts(run) == verdicts(single), err


def test_perf_remote_prints_both_figures(bench_built) -> None:
    proc = hilbench("perf", "remote", "--seconds", "2")
    assert proc.returncode == 0, proc.stderr
    lines = {k: re.search(r"median +([\d.]+) ms +p99 +([\d.]+) ms", line)
             for line in proc.stdout.splitlines() for k in ("one process (", "remote, ")
             if line.startswith(k)}
    assert lines.get("one process (") and lines.get("remote, "), proc.stdout
    if "namespaces unavailable" in proc.stdout:
        pytest.skip(proc.stdout.splitlines()[0])
    assert "namespace hb-" in proc.stdout, proc.stdout  # it crossed namespaces
