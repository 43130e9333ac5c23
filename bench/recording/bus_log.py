"""Reading a run's bus.jsonl (the recorder's file) back into samples."""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

BUS_LOG = "bus.jsonl"


def iter_samples(run_dir: Path) -> Iterator[tuple[str, dict[str, Any]]]:
    """Every (key, payload) of run_dir/bus.jsonl in recorded order.

    A torn last line (the run crashed mid-write) is skipped; any other bad line is an error
    naming the file and line, since it means the file is not a recorder's.
    """
    path = Path(run_dir) / BUS_LOG
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no bus recording (expected the recorder's {BUS_LOG})")
    with open(path, encoding="utf-8") as f:
        lines = f.readlines()
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            key, payload = row["key"], row["p"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            if n == len(lines) and not line.endswith("\n"):
                return
            raise ValueError(f"{path}:{n}: not a recorder line {{key, p}} ({exc})") from None
        yield str(key), payload


def load_series(run_dir: Path) -> dict[str, list[dict[str, Any]]]:
    """The run's samples grouped by key suffix, each list in recorded order."""
    series: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for key, payload in iter_samples(run_dir):
        series[key].append(payload)
    return dict(series)
