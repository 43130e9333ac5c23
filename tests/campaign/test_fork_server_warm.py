"""The campaign's fork server starts runs warm: a run forked from it imports nothing and
reads neither the CAN database nor the FMU's description again (hilbench.campaign.warm)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from support import REPO_ROOT

SCENARIO = REPO_ROOT / "src/hilbench/campaigns/scenarios/cylinder_near.toml"

#: Runs in a fresh interpreter: what the fork server does, then one run as a forked child
#: runs it; prints what the run had to load for itself.
PROBE = """
import json, sys
import hilbench.campaign.warm
from hilbench.plant import fmu
from hilbench.protocol import can_codec

warm = {"fmu": len(fmu._unpacked), "dbc": can_codec._load.cache_info().currsize}
before = set(sys.modules)
misses = can_codec._load.cache_info().misses
from hilbench.cli import main
status = main(["run", sys.argv[1], "--clock", "lockstep", "--out", sys.argv[2]])
new = sorted(m for m in set(sys.modules) - before
             if m.split(".")[0] not in sys.stdlib_module_names)
print(json.dumps({"status": status, "warm": warm, "new": new, "fmu": len(fmu._unpacked),
                  "dbc_parsed": can_codec._load.cache_info().misses - misses}))
"""


def test_a_run_after_the_warm_up_loads_nothing_of_its_own(bench_built: Path,
                                                         tmp_path: Path) -> None:
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "src/hilbench/lockstep")], check=True)
    done = subprocess.run([sys.executable, "-c", PROBE, str(SCENARIO), str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300, cwd=REPO_ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["status"] == 0
    assert seen["warm"] == {"fmu": 1, "dbc": 1}, "the warm-up did not fill the caches"
    # A module listed here is imported by every forked run: add it to warm.RUN_MODULES.
    assert seen["new"] == []
    assert seen["fmu"] == 1 and seen["dbc_parsed"] == 0
