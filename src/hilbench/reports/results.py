"""results.json: one record per run (scenario, seed, DUT, verdicts, metrics, timing)."""

from __future__ import annotations

import contextlib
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


def write_results(path: Path, records: Sequence[dict[str, Any]],
                  interrupted: dict[str, Any] | None = None) -> None:
    """Write results.json atomically, so a crash never leaves half a file; a full disk
    leaves the previous results.json as it was (OSError ENOSPC is raised)."""
    tmp = path.with_suffix(".json.tmp")
    doc: dict[str, Any] = {"version": 1, "runs": list(records)}
    if interrupted is not None:
        doc["interrupted"] = interrupted
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    os.replace(tmp, path)
