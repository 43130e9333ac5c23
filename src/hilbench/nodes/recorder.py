"""Recorder: every sample on the run's bus, in arrival order, into `bus.jsonl`.

One JSON object per line, `{"key": ..., "p": payload}` (hilbench.recording.bus_log). Every
BATCH_STEPS steps the samples not yet written go to the file in one write(): encoding
costs ~0.6 us a sample, so this stays in the stepping thread. A crash of the bench loses
at most the last BATCH_STEPS steps (50 ms of sim time): what was written is in the
kernel's hands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hilbench.nodes.base import Node, RunContext
from hilbench.recording.bus_log import BUS_LOG, BusLogWriter

#: Steps of samples per write(). A helper process used to take the encoding off the
#: stepping thread; its wake-ups cost more than the encoding does now (on a 2-vCPU VM,
#: ~150 us of the bench's core per batch in lockstep).
BATCH_STEPS = 5


class RecorderNode(Node):
    name = "recorder"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.path: Path = ctx.run_dir / BUS_LOG
        #: key -> its samples in order (what the oracles judge), and every (key, payload).
        self.series: dict[str, list[dict[str, Any]]] = {}
        self.rows: list[tuple[str, Any]] = []
        rows, series = self.rows, self.series

        # A subscriber rather than a queue drained each step: nothing to do per sample but
        # two appends. Zenoh may call it from its threads (realtime): appends and
        # setdefault are atomic, and the step only reads what is already there.
        def on_sample(key: str, payload: Any) -> None:
            rows.append((key, payload))
            samples = series.get(key)
            if samples is None:
                samples = series.setdefault(key, [])
            samples.append(payload)

        ctx.bus.subscribe("**", on_sample)
        ctx.samples = rows  # the live view (hilbench.live) reads them too
        self._written = 0  # rows in the file so far
        self._steps = 0
        self._log: BusLogWriter | None = BusLogWriter(self.path)

    def step(self, t: float) -> None:
        self._steps += 1
        if self._steps % BATCH_STEPS == 0:
            self._write()

    def _write(self) -> None:
        """Append the rows not yet written."""
        end = len(self.rows)  # samples arriving meanwhile (realtime) wait for the next batch
        if self._log is None or self._written == end:
            return
        batch = self.rows[self._written:end]
        self._written = end
        self._log.write(batch)

    def stop(self) -> None:
        log = getattr(self, "_log", None)
        if log is None:
            return
        try:
            self._write()
        finally:
            self._log = None
            log.close()
