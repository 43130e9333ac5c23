"""Helpers of the split-run security tests: certificates, a split run, one-process verdicts."""

from __future__ import annotations

import json
import socket
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from support import HILBENCH, REPO_ROOT, degraded, hilbench, results

from hilbench.netns import Host

LOCAL = Host(None, "127.0.0.1")
REMOTE_NODES = ("plant", "driver", "world")




def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_certs(directory: Path) -> Path:
    proc = hilbench("certs", str(directory), "--observer")
    assert proc.returncode == 0, proc.stderr
    return directory


def one_process_run(scenario: Path, out: Path) -> dict:
    """The scenario in one process in real time, repeated once if it fell behind the wall
    clock; on a machine too loaded for that, its lockstep run (the same verdicts by design,
    tests/lockstep), so that the split run is held against evidence, not against load."""
    for attempt in range(2):
        o = out / f"attempt{attempt}"
        hilbench("run", str(scenario), "--out", str(o), "--repeat-degraded", "0")
        (run,) = results(o)
        if not degraded(run):
            return run
    hilbench("run", str(scenario), "--out", str(out / "lockstep"), "--clock", "lockstep")
    (run,) = results(out / "lockstep")
    return run


class SplitRun:
    """`hilbench run --remote-node ...` on one host and `hilbench node ...` on another."""

    def __init__(self, scenario: Path, out: Path, tls: Path, run_id: str, port: int,
                 runner: Host = LOCAL, nodes_host: Host = LOCAL,
                 nodes: Sequence[str] = REMOTE_NODES, runner_args: Sequence[str] = (),
                 node_args: Sequence[str] = ()) -> None:
        self.out = out
        self.endpoint = f"tls/{runner.address}:{port}"
        argv = [*HILBENCH, "run", str(scenario), "--out", str(out), "--run-id", run_id,
                "--zenoh-listen", self.endpoint, "--tls", str(tls), *runner_args]
        for n in nodes:
            argv += ["--remote-node", n]
        self.runner = subprocess.Popen(runner.command(argv), cwd=REPO_ROOT, text=True,
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(1.0)
        self.nodes = [subprocess.Popen(nodes_host.command(
            [*HILBENCH, "node", n, "--scenario", str(scenario), "--run-id", run_id,
             "--connect", self.endpoint, "--tls", str(tls), "--out", str(out / f"node-{n}"),
             *node_args]),
            cwd=REPO_ROOT, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            for n in nodes]

    def finish(self) -> tuple[dict, str]:
        """Wait for every process; the run's record and the runner's stderr."""
        try:
            _out, err = self.runner.communicate(timeout=300)
            node_errs = [p.communicate(timeout=60)[1] for p in self.nodes]
        finally:
            for p in [self.runner, *self.nodes]:
                if p.poll() is None:
                    p.kill()
                    p.wait()
        for p, e in zip(self.nodes, node_errs, strict=True):
            assert p.returncode == 0, e
        (run,) = results(self.out)
        return run, err


def bus_keys(run: dict) -> set[str]:
    keys = set()
    with open(Path(run["run_dir"]) / "bus.jsonl", encoding="utf-8") as f:
        for line in f:
            keys.add(json.loads(line)["key"])
    return keys
