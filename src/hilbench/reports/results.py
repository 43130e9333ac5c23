"""results.json: one record per run (scenario, seed, DUT, verdicts, metrics, timing)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def reproduce_command(record: dict[str, Any]) -> str:
    """The command line that reruns one recorded run."""
    import shlex

    parts = ["hilbench", "run", record["scenario_path"], "--seed", str(record["seed"])]
    if record.get("timing", {}).get("clock") == "lockstep":
        parts += ["--clock", "lockstep"]
    for fault in record.get("cli_faults", ()):
        parts += ["--fault", fault]
    if record.get("dut") and record["dut"] != "external":
        parts += ["--controller", record["dut"]]
    return shlex.join(parts)


def write_results(path: Path, records: Sequence[dict[str, Any]]) -> None:
    """Write results.json atomically, so a crash never leaves half a file."""
    tmp = path.with_suffix(".json.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump({"version": 1, "runs": list(records)}, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
