"""`hilbench perf campaign-hosts`: campaign runs per hour over 1, 2 and 3 worker hosts.

The hosts are network namespaces on one switch (`hilbench.netns.star_hosts`): the Dask
scheduler and `hilbench campaign --scheduler tls://...` on one, one `dask worker
--nthreads 1` on each of the others, all over Dask mutual TLS with the lab's certificates
(`hilbench certs --dask`). Every level runs the same small lockstep campaign from an empty
store. Figures per level:

* runs/h: planned runs over the campaign process's wall time (its start included);
* ideal: the one-worker figure times the worker count (what perfect scaling would give);
* 2-core limit (or however many this machine has): cores x 3600 / the CPU seconds a run
  cost (run processes, the DUT, the CAN hub, the worker and scheduler's share), the most
  runs per hour this machine can give whatever the worker count. The namespaces are hosts
  on the network, not on the CPU: every "host" here shares the same cores.

Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hilbench.netns import Host, NetnsUnavailable, star_hosts

WORKER_LEVELS = (1, 2, 3)
PORT = 8786
RUNS = 18  # per level: divisible by 1, 2 and 3 workers, so no level has a lone tail run
SUBNET = 248


def _campaign_file(folder: Path, runs: int, seconds: float) -> Path:
    path = folder / "hosts.toml"
    path.write_text(
        f'name = "perf-hosts"\nscenarios = ["safety/ahead.toml"]\n'
        f"seeds = {{first = 0, count = {runs}}}\n"
        f'[run]\nduration = {seconds}\nclock = "lockstep"\n'
        f'[design]\ntype = "grid"\nbudget = {runs}\nbaseline = true\n', encoding="utf-8")
    return path


def _tls_args(lab: Path) -> list[str]:
    return ["--tls-ca-file", str(lab / "ca.pem"), "--tls-cert", str(lab / "hilbench-dask.pem"),
            "--tls-key", str(lab / "hilbench-dask.key")]


def _children_cpu() -> float:
    # Every process of a level is our child (ip netns exec execs its command) and is reaped
    # before the level ends, so its CPU and that of what it waited for is counted here.
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _env() -> dict[str, str]:
    src = str(Path(__file__).resolve().parents[2])
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (src, os.environ.get("PYTHONPATH")) if p))


def _wait_for_workers(hub: Host, address: str, lab: Path, count: int) -> None:
    probe = ("import sys\nfrom pathlib import Path\nfrom distributed import Client\n"
             "from hilbench.security.options import dask_security\n"
             "with Client(sys.argv[1], timeout='30s', security=dask_security(Path(sys.argv[2])))"
             " as c:\n    c.wait_for_workers(int(sys.argv[3]), timeout=60)\n")
    proc = subprocess.run(hub.command([sys.executable, "-c", probe, address, str(lab),
                                       str(count)]),
                          env=_env(), capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"{count} Dask worker(s) never joined {address}: "
                           f"{proc.stderr.strip()[-400:]}")


def measure(workers: int, campaign: Path, lab: Path, out: Path) -> dict[str, float]:
    """One level: the campaign over `workers` worker hosts; its figures."""
    from hilbench.campaign.store import CampaignStore

    env = _env()
    procs: list[subprocess.Popen] = []
    cpu0 = _children_cpu()
    load = os.getloadavg()[0]
    try:
        with star_hosts(f"c{os.getpid() % 100000}", SUBNET, workers) as (hub, hosts):
            address = f"tls://{hub.address}:{PORT}"
            procs.append(subprocess.Popen(hub.command(
                [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", hub.address,
                 "--port", str(PORT), "--protocol", "tls", "--dashboard-address", ":0",
                 *_tls_args(lab)]), env=env, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL))
            procs += [subprocess.Popen(host.command(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
                 "1", "--no-nanny", "--name", f"w{i}", "--dashboard-address", ":0",
                 *_tls_args(lab)]), env=env, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL) for i, host in enumerate(hosts)]
            _wait_for_workers(hub, address, lab, workers)
            t0 = time.monotonic()
            proc = subprocess.run(hub.command(
                [sys.executable, "-m", "hilbench", "campaign", str(campaign), "--out", str(out),
                 "--scheduler", address, "--tls", str(lab), "--minimise", "0",
                 "--no-progress"]), env=env, capture_output=True, text=True, timeout=900)
            wall = time.monotonic() - t0
            if proc.returncode not in (0, 1):
                raise RuntimeError(f"the campaign over {workers} worker(s) failed: "
                                   f"{proc.stderr.strip()[-600:]}")
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
    cpu = _children_cpu() - cpu0
    with CampaignStore(out / "campaign.sqlite") as store:
        final = store.final_runs()
    done = [r for r in final if r.record is not None]
    n = max(len(final), 1)
    return {"workers": workers, "runs": len(final), "done": len(done), "wall_s": wall,
            "runs_per_h": len(final) / wall * 3600, "cpu_per_run_s": cpu / n,
            "run_wall_s": sum(r.record["wall_s"] for r in done) / max(len(done), 1),
            "load": load}


def main(args: argparse.Namespace) -> int:
    """Print runs/hour at 1, 2, 3 worker hosts against the ideal and the CPU limit."""
    from hilbench.security import certs
    from hilbench.security.options import CAMPAIGN_ROLE, DASK_ROLE

    seconds = args.seconds or 10.0
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="hb-perf-hosts-") as tmp:
        folder = Path(tmp)
        lab = folder / "lab"
        authority = certs.make_authority(lab)
        for role in (CAMPAIGN_ROLE, DASK_ROLE):
            certs.issue(authority, lab, role)
        campaign = _campaign_file(folder, RUNS, seconds)
        print(f"campaign over worker hosts: {RUNS} lockstep runs of safety/ahead.toml, "
              f"{seconds:g} s sim time each; the scheduler and the campaign in one network "
              f"namespace, one `dask worker --nthreads 1` in each worker namespace, Dask "
              f"mutual TLS; {cores} CPU cores shared by every namespace (and whatever else "
              f"runs on this machine)")
        print(f"{'workers':>7} {'runs':>4} {'wall s':>7} {'runs/h':>7} {'ideal/h':>8} "
              f"{'of ideal':>8} {'cpu s/run':>9} {'cpu limit/h':>11} {'run wall s':>10} "
              f"{'load':>5}", flush=True)
        first: float | None = None
        for workers in WORKER_LEVELS:
            try:
                f = measure(workers, campaign, lab, folder / f"out{workers}")
            except NetnsUnavailable as exc:
                print(f"network namespaces unavailable ({exc}); nothing measured")
                return 0
            first = first or f["runs_per_h"]
            ideal = first * workers
            limit = cores * 3600 / f["cpu_per_run_s"] if f["cpu_per_run_s"] else float("inf")
            print(f"{workers:>7} {f['runs']:>4} {f['wall_s']:>7.1f} {f['runs_per_h']:>7.0f} "
                  f"{ideal:>8.0f} {f['runs_per_h'] / ideal:>8.0%} {f['cpu_per_run_s']:>9.2f} "
                  f"{limit:>11.0f} {f['run_wall_s']:>10.2f} {f['load']:>5.2f}", flush=True)
    with contextlib.suppress(OSError):
        print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"ideal = the 1-worker runs/h x workers; cpu limit = {cores} cores x 3600 / cpu "
          f"s/run: this machine has {cores} cores, so beyond {cores} busy workers (and "
          f"before, with the guest and the other engineers' work on the same cores) more "
          f"worker hosts cannot add runs/h here; on real hosts each brings its own cores")
    return 0
