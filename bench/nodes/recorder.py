"""Recorder: every sample on the run's bus, in arrival order, into `bus.jsonl`.

One JSON object per line, `{"key": ..., "p": payload}` (bench.recording.bus_log). Every
BATCH_STEPS steps the samples go, marshalled, down a pipe to a writer process that turns
them into lines and flushes them: JSON costs ~3 us a sample, marshal ~0.4, and the writer
(at a lower priority) runs while the bench waits for the DUT. A crash of the bench loses
at most the last BATCH_STEPS steps (50 ms; the writer drains the pipe before it exits).
If the writer cannot start or dies, the recorder writes the file itself, whole, from the
samples it holds.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import subprocess
import sys
from pathlib import Path
from typing import IO, Any

from bench.nodes.base import Node, RunContext
from bench.recording import bus_log
from bench.recording.bus_log import BUS_LOG, LineFormatter, pack_batch

#: Steps of samples per batch: each batch wakes the writer, which costs the bench a
#: context switch or two (measured: one batch a step made the recorder 2x slower).
BATCH_STEPS = 5
#: The writer's pipe: room for seconds of samples, so a busy writer never stalls a step.
PIPE_BYTES = 1 << 20
#: How long stop() waits for the writer to finish the file.
WRITER_EXIT_S = 60.0


class RecorderNode(Node):
    name = "recorder"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.path: Path = ctx.run_dir / BUS_LOG
        #: key -> its samples in order, and every (key, payload) in order (kept whole: the
        #: file is rewritten from it if the writer fails).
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
        self._sent = 0  # rows handed to the writer (or written here) so far
        self._steps = 0
        self._writer: subprocess.Popen[bytes] | None = None
        self._file: IO[str] | None = None  # set when the recorder writes the file itself
        self._formatter = LineFormatter()
        self._stopped = False
        #: Why the recorder writes the file itself (None while the writer process does).
        self.writing_here: str | None = None
        try:
            self._writer = subprocess.Popen(
                [sys.executable, "-I", "-S", bus_log.__file__, str(self.path)],
                stdin=subprocess.PIPE)
        except OSError as exc:
            self._write_here(f"the bus.jsonl writer did not start ({exc})")
            return
        assert self._writer.stdin is not None
        with contextlib.suppress(OSError):
            fcntl.fcntl(self._writer.stdin.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)

    def step(self, t: float) -> None:
        self._steps += 1
        if self._steps % BATCH_STEPS == 0:
            self._send()

    def _send(self) -> None:
        """Hand the rows not yet sent to the writer (or write them here)."""
        end = len(self.rows)  # samples arriving meanwhile (realtime) wait for the next batch
        if self._sent == end:
            return
        batch = self.rows[self._sent:end]
        self._sent = end
        if self._file is not None:
            self._file.write(self._formatter.lines(batch))
            self._file.flush()
            return
        assert self._writer is not None and self._writer.stdin is not None
        try:
            _write_all(self._writer.stdin.fileno(), pack_batch(batch))
        except OSError as exc:
            self._write_here(f"the bus.jsonl writer went away ({exc})")

    def _write_here(self, why: str) -> None:
        """From now on write bus.jsonl in this process, starting over with every sample."""
        print(f"recorder: {why}; writing {self.path} in the bench process", file=sys.stderr)
        self.writing_here = why
        self._end_writer(kill=True)
        self._file = open(self.path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop()
        self._file.write(self._formatter.lines(self.rows[:self._sent]))
        self._file.flush()

    def _end_writer(self, kill: bool) -> int | None:
        """Close the writer's pipe and wait for it; its exit status (None if there was none)."""
        writer, self._writer = self._writer, None
        if writer is None:
            return None
        with contextlib.suppress(OSError):
            if writer.stdin is not None:
                writer.stdin.close()
        if kill:
            writer.kill()
        try:
            return writer.wait(timeout=WRITER_EXIT_S)
        except subprocess.TimeoutExpired:
            writer.kill()
            return writer.wait()

    def stop(self) -> None:
        if self._stopped or not hasattr(self, "rows"):
            return
        self._stopped = True
        self._send()
        if self._writer is not None:
            status = self._end_writer(kill=False)
            if status != 0:
                self._write_here(f"the bus.jsonl writer exited with status {status}")
        if self._file is not None:
            self._file.close()


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]
