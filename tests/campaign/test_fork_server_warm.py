"""The campaign's fork server starts runs warm: a run forked from it imports nothing and
reads neither the CAN database nor the FMU's description again (hilbench.campaign.warm)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from support import REPO_ROOT

SCENARIO = REPO_ROOT / "src/hilbench/campaigns/scenarios/cylinder_near.toml"

#: Runs in a fresh interpreter: what the fork server does, then one run forked from it
#: through the campaign's own entry (child.run_forked); the child writes down what it had
#: to load for itself.
PROBE = """
import gc, json, os, sys
import hilbench.campaign.warm
from hilbench.plant import fmu
from hilbench.protocol import can_codec

scenario, out, report = sys.argv[1:]
warm = {"fmu": len(fmu._unpacked), "dbc": can_codec._load.cache_info().currsize}
# Only the run command is warmed: the other commands' modules would only slow the server.
commands = sorted(m for m in sys.modules if m.startswith("hilbench.commands."))
frozen = gc.get_freeze_count()
before = set(sys.modules)
misses = can_codec._load.cache_info().misses
pid = os.fork()
if pid == 0:
    status = None
    try:
        from hilbench.campaign.child import run_forked  # as the fork server unpickles it
        run_forked(["run", scenario, "--clock", "lockstep", "--out", out],
                   out + ".log", os.getppid())
    except SystemExit as exc:
        status = exc.code
    new = sorted(m for m in set(sys.modules) - before
                 if m.split(".")[0] not in sys.stdlib_module_names)
    with open(report, "w") as f:
        json.dump({"status": status, "warm": warm, "new": new, "fmu": len(fmu._unpacked),
                   "dbc_parsed": can_codec._load.cache_info().misses - misses,
                   "commands": commands, "frozen": frozen}, f)
    os._exit(0)
os.waitpid(pid, 0)
"""


def test_a_run_after_the_warm_up_loads_nothing_of_its_own(bench_built: Path,
                                                         tmp_path: Path) -> None:
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "src/hilbench/lockstep")], check=True)
    report = tmp_path / "seen.json"
    done = subprocess.run([sys.executable, "-c", PROBE, str(SCENARIO), str(tmp_path / "out"),
                           str(report)], capture_output=True, text=True, timeout=300,
                          cwd=REPO_ROOT)
    assert done.returncode == 0 and report.exists(), (
        done.stderr[-2000:] + (tmp_path / "out.log").read_text()[-2000:])
    seen = json.loads(report.read_text())
    assert seen["status"] == 0, (tmp_path / "out.log").read_text()[-2000:]
    assert seen["warm"] == {"fmu": 1, "dbc": 1}, "the warm-up did not fill the caches"
    # A module listed here is imported by every forked run: add it to warm.RUN_MODULES.
    assert seen["new"] == []
    assert seen["fmu"] == 1 and seen["dbc_parsed"] == 0
    # The server holds the run command's modules and no other command's (cli.build_parser),
    # with its preload frozen (long_lived.py) so that runs forked from it never walk it.
    assert [m for m in seen["commands"] if m != "hilbench.commands.options"] == [
        "hilbench.commands.run"]
    assert seen["frozen"] > 10_000


def test_a_forked_campaign_leaves_nothing_in_the_temporary_folder(bench_built: Path,
                                                                  tmp_path: Path) -> None:
    """Forked runs end with os._exit, so a temporary folder a run made itself was never
    removed: each one used to leave its extracted FMU behind. The warm-up extracts it once,
    in the fork server, which removes it when the campaign ends."""
    from hilbench.perf.lockstep import SCALING_CAMPAIGN

    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "src/hilbench/lockstep")], check=True)
    spec = tmp_path / "two.toml"
    spec.write_text(SCALING_CAMPAIGN.format(scenario=SCENARIO, seeds=[1], budget=2))
    temp = tmp_path / "tmp"
    temp.mkdir()
    done = subprocess.run([sys.executable, "-m", "hilbench", "campaign", str(spec),
                           "--workers", "2", "--minimise", "0", "--no-progress",
                           "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300, cwd=REPO_ROOT,
                          env={**os.environ, "TMPDIR": str(temp)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert len(list((tmp_path / "out" / "runs").glob("*/results.json"))) == 2
    assert sorted(p.name for p in temp.iterdir()) == []
