"""Recorder: every sample on the run's bus, in arrival order, into `bus.jsonl`.

One JSON object per line, `{"key": ..., "p": payload}`; lines are flushed every
step so a crash loses at most 10 ms of the record.
"""

from __future__ import annotations

import json
from collections import defaultdict
from typing import Any

from bench.nodes.base import Node, RunContext

# One encoder for the run: json.dumps with separators builds a new one per call.
_ENCODE = json.JSONEncoder(separators=(",", ":")).encode


class RecorderNode(Node):
    name = "recorder"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.samples = ctx.bus.queue("**")
        self.file = open(ctx.run_dir / "bus.jsonl", "w", encoding="utf-8")  # noqa: SIM115
        self.series: dict[str, list[dict[str, Any]]] = defaultdict(list)

    def step(self, t: float) -> None:
        lines: list[str] = []
        samples, series = self.samples, self.series
        while not samples.empty():
            key, payload = samples.get()
            series[key].append(payload)
            lines.append(_ENCODE({"key": key, "p": payload}))
        if lines:
            lines.append("")
            self.file.write("\n".join(lines))
            self.file.flush()

    def stop(self) -> None:
        f = getattr(self, "file", None)
        if f is not None and not f.closed:
            self.step(0.0)
            f.close()
