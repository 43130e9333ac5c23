"""Recorder: every sample on the run's bus, in arrival order, into `bus.jsonl`.

One JSON object per line, `{"key": ..., "p": payload}`; lines are flushed every
step so a crash loses at most 10 ms of the record.
"""

from __future__ import annotations

import json
from collections import defaultdict
from typing import Any

from bench.nodes.base import Node, RunContext


class RecorderNode(Node):
    name = "recorder"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.samples = ctx.bus.queue("**")
        self.file = open(ctx.run_dir / "bus.jsonl", "w", encoding="utf-8")  # noqa: SIM115
        self.series: dict[str, list[dict[str, Any]]] = defaultdict(list)

    def step(self, t: float) -> None:
        wrote = False
        while not self.samples.empty():
            key, payload = self.samples.get()
            self.series[key].append(payload)
            self.file.write(json.dumps({"key": key, "p": payload}, separators=(",", ":")))
            self.file.write("\n")
            wrote = True
        if wrote:
            self.file.flush()

    def stop(self) -> None:
        f = getattr(self, "file", None)
        if f is not None and not f.closed:
            self.step(0.0)
            f.close()
