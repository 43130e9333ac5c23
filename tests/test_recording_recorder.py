"""The recorder's bus.jsonl: the same bytes json.dumps gives, through its writer process,
when the writer dies, and after the bench itself is killed."""

from __future__ import annotations

import enum
import io
import json
import math
import os
import random
import signal
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.nodes import recorder as recorder_module
from bench.nodes.base import RunContext
from bench.nodes.recorder import BATCH_STEPS, RecorderNode
from bench.recording.bus_log import LineFormatter, iter_samples, pack_batch, write_batches

_DUMPS = json.JSONEncoder(separators=(",", ":")).encode


class _Bus:
    """The one call the recorder makes on the run's bus; put() plays the other nodes."""

    def __init__(self) -> None:
        self.handlers: list[Callable[[str, Any], None]] = []

    def subscribe(self, suffix: str, handler: Callable[[str, Any], None]) -> None:
        assert suffix == "**"
        self.handlers.append(handler)

    def put(self, sample: tuple[str, Any]) -> None:
        for h in self.handlers:
            h(*sample)


def _recorder(tmp_path: Path) -> tuple[RecorderNode, _Bus]:
    bus = _Bus()
    node = RecorderNode()
    node.start(RunContext(bus=bus, run_dir=tmp_path, scenario=None, seed=0))  # type: ignore[arg-type]
    return node, bus


def _value(rng: random.Random, depth: int = 0) -> Any:
    pick = rng.randrange(12 if depth < 2 else 8)
    if pick == 0:
        return rng.uniform(-1e3, 1e3)
    if pick == 1:
        return rng.choice([0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300, 5e-324, 1e300])
    if pick == 2:
        return rng.randrange(-(1 << 70), 1 << 70)
    if pick == 3:
        return rng.choice([True, False, None])
    if pick == 4:
        return "".join(rng.choice('ab"\\\n\t\x00é€😀/') for _ in range(rng.randrange(6)))
    if pick == 5:
        return round(rng.uniform(-5, 5), 6)
    if pick == 6:
        return rng.uniform(-1e-9, 1e-9)
    if pick == 7:
        return rng.randrange(256)
    if pick in (8, 9):
        return [_value(rng, depth + 1) for _ in range(rng.randrange(4))]
    if pick == 10:
        return tuple(_value(rng, depth + 1) for _ in range(rng.randrange(3)))
    return _payload(rng, depth + 1)


def _payload(rng: random.Random, depth: int = 0) -> dict[str, Any]:
    return {rng.choice(["t", "x", "v_d", "signals", "d", "é", "a\"b"]) + str(k): _value(rng, depth)
            for k in range(rng.randrange(1, 6))}


def _samples(seed: int, n: int) -> list[tuple[str, dict[str, Any]]]:
    rng = random.Random(seed)
    keys = ["clock", "plant/state", "can/ODOMETRY", "sonar/scan", "dut/event", "ünï/code"]
    return [(rng.choice(keys), _payload(rng)) for _ in range(n)]


def _expected(samples: list[tuple[str, dict[str, Any]]]) -> str:
    return "".join(_DUMPS({"key": k, "p": p}) + "\n" for k, p in samples)


def test_lines_are_json_dumps_byte_for_byte() -> None:
    samples = _samples(1, 5000)
    assert LineFormatter().lines(samples) == _expected(samples)


def test_batches_through_a_pipe_are_the_same_lines(tmp_path: Path) -> None:
    samples = _samples(2, 3000)
    stream = b"".join(pack_batch(samples[i:i + 7]) for i in range(0, len(samples), 7))
    torn = pack_batch(samples[:3])[:-1]  # the bench died in the middle of a batch
    assert write_batches(io.BytesIO(stream + torn), tmp_path / "b.jsonl") == len(samples)
    assert (tmp_path / "b.jsonl").read_text(encoding="utf-8") == _expected(samples)


def test_recorder_file_and_series(tmp_path: Path) -> None:
    node, bus = _recorder(tmp_path)
    samples = _samples(3, 4000)
    rng = random.Random(3)
    i = 0
    while i < len(samples):
        for s in samples[i:i + rng.randrange(12)]:
            bus.put(s)
            i += 1
        node.step(i * 0.01)
    node.stop()
    node.stop()
    assert node.writing_here is None  # the writer process wrote it all
    assert (tmp_path / "bus.jsonl").read_text(encoding="utf-8") == _expected(samples)
    assert sum(len(v) for v in node.series.values()) == len(samples)
    assert [p for k, p in samples if k == "clock"] == node.series["clock"]
    # And the readers read it: non-finite floats and all.
    assert len(list(iter_samples(tmp_path))) == len(samples)


def test_a_writer_that_dies_is_replaced_without_losing_a_line(tmp_path: Path) -> None:
    node, bus = _recorder(tmp_path)
    samples = _samples(4, 600)
    for k, s in enumerate(samples):
        bus.put(s)
        node.step(k * 0.01)
        if k == 200:
            assert node._writer is not None
            node._writer.kill()
            node._writer.wait()
    node.stop()
    assert (tmp_path / "bus.jsonl").read_text(encoding="utf-8") == _expected(samples)


def test_no_writer_process_at_all(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(recorder_module.sys, "executable", str(tmp_path / "no-python"))
    node, bus = _recorder(tmp_path)
    samples = _samples(5, 300)
    for k, s in enumerate(samples):
        bus.put(s)
        node.step(k * 0.01)
    node.stop()
    assert (tmp_path / "bus.jsonl").read_text(encoding="utf-8") == _expected(samples)


def test_a_killed_bench_loses_at_most_the_unsent_steps(tmp_path: Path) -> None:
    # A bench process records 103 steps of one sample each, then dies by SIGKILL: the
    # writer still writes every batch it was sent, which is all but the last few steps.
    script = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        from tests.test_recording_recorder import _recorder
        node, bus = _recorder(Path({str(tmp_path)!r}))
        for k in range(103):
            bus.put(("clock", {{"t": k / 100}}))
            node.step(k / 100)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    proc = subprocess.run([sys.executable, "-c", script], env=env, timeout=60)
    assert proc.returncode == -signal.SIGKILL
    path = tmp_path / "bus.jsonl"
    for _ in range(200):  # the orphaned writer finishes on its own
        lines = path.read_text(encoding="utf-8").splitlines() if path.exists() else []
        if len(lines) == 103 - 103 % BATCH_STEPS:
            break
        subprocess.run(["sleep", "0.05"], check=True)
    assert lines == [_DUMPS({"key": "clock", "p": {"t": k / 100}})
                     for k in range(103 - 103 % BATCH_STEPS)]


class _Code(enum.IntEnum):
    READY = 3


def test_types_marshal_refuses_or_mangles_still_give_the_same_json(tmp_path: Path) -> None:
    node, bus = _recorder(tmp_path)
    samples: list[tuple[str, dict[str, Any]]] = [
        ("dut/event", {"t": k / 100, "code": _Code.READY}) for k in range(20)]
    for k, s in enumerate(samples):
        bus.put(s)
        node.step(k / 100)
    assert node.writing_here is None  # an IntEnum goes as its JSON: the writer carries on
    # numpy floats would reach the writer as bytes: it fails, the recorder takes over.
    more = [("world/contact", {"t": 0.2 + k / 100, "clearance": np.float64(k / 7)})
            for k in range(20)]
    for k, s in enumerate(more):
        bus.put(s)
        node.step(0.2 + k / 100)
    node.stop()
    assert node.writing_here is not None
    assert (tmp_path / "bus.jsonl").read_text(encoding="utf-8") == _expected(samples + more)
