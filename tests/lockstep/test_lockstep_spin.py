"""src/hilbench/lockstep/spin.py: spin-waits that give way to sleeping on a contended machine.

Checked with real scheduling: a child process pins itself to one CPU, first alone, then
beside a busy loop pinned to the same CPU, and reports what its yields saw.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

from support import REPO_ROOT

ROOT = REPO_ROOT

PROBE = textwrap.dedent("""
    import json, os, subprocess, sys, time
    from hilbench.lockstep.spin import Spin
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    alone = Spin()
    alone_hot = sum(alone.yield_core() for _ in range(1000))
    hog = subprocess.Popen([sys.executable, "-c",
                            f"import os\\nos.sched_setaffinity(0, {{{cpu}}})\\nwhile True: pass"])
    try:
        time.sleep(0.2)  # the busy loop is running on our CPU
        shared = Spin()
        results = [shared.yield_core() for _ in range(50)]
        print(json.dumps({"alone_hot": alone_hot, "alone_gave_way": alone.gave_way,
                          "shared_late": results.count(False),
                          "shared_gave_way": shared.gave_way, "shared_hot": shared.hot()}))
    finally:
        hog.kill()
        hog.wait()
""")


def _probe() -> dict:
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_yields_on_a_core_nobody_else_wants_keep_spinning_and_a_shared_core_stops_it() -> None:
    seen = _probe()
    # Alone on its CPU a yield comes straight back: spinning stays on (a kernel thread
    # or a VM stall now and then costs a few of a thousand: 986-1000 seen here).
    assert seen["alone_hot"] >= 900, seen
    assert seen["alone_gave_way"] == 1000 - seen["alone_hot"]
    # Beside a busy loop a yield hands it a time slice: that is seen, counted, and the
    # waits go to sleeping for a while (hot() is False right after).
    assert seen["shared_late"] >= 1, seen
    assert seen["shared_gave_way"] == seen["shared_late"]
    assert seen["shared_hot"] is False
