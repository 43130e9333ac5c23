"""The recorder's bus.jsonl: every sample reads back as it was put, whatever its types,
also after the bench itself is killed, and a full disk is named."""

from __future__ import annotations

import enum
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
from support import REPO_ROOT

from hilbench.nodes.base import RunContext
from hilbench.nodes.recorder import BATCH_STEPS, RecorderNode
from hilbench.recording.bus_log import BusLogWriter, LineEncoder, iter_samples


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


def _plain(value: Any) -> Any:
    """What a value reads back as: JSON has no NaN or tuples, numpy scalars are numbers."""
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, enum.IntEnum):
        return int(value)
    return value


def _read_back(path: Path) -> list[tuple[str, Any]]:
    return [(row["key"], row["p"]) for row in map(json.loads, path.read_text("utf-8").splitlines())]


def _same(a: Any, b: Any) -> bool:
    """Equal, telling -0.0 from 0.0 (a recording must keep the sign of a zero)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b and math.copysign(1, a) == math.copysign(1, b)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def _assert_recorded(path: Path, samples: list[tuple[str, Any]]) -> None:
    got = _read_back(path)
    assert len(got) == len(samples)
    for (k, p), (gk, gp) in zip(samples, got, strict=True):
        assert gk == k and _same(gp, _plain(p)), (k, p, gp)


def test_lines_read_back_as_the_samples_were_put() -> None:
    samples = _samples(1, 5000)
    data = LineEncoder().lines(samples)
    lines = data.decode("utf-8").splitlines(keepends=True)
    assert len(lines) == len(samples) and all(line.endswith("}\n") for line in lines)
    rows = [json.loads(line) for line in lines]  # plain JSON: no NaN, no Infinity
    for (k, p), row in zip(samples, rows, strict=True):
        assert row["key"] == k and _same(row["p"], _plain(p))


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
    _assert_recorded(tmp_path / "bus.jsonl", samples)
    assert sum(len(v) for v in node.series.values()) == len(samples)
    assert [p for k, p in samples if k == "clock"] == node.series["clock"]
    # And the bench's own reader reads it.
    assert len(list(iter_samples(tmp_path))) == len(samples)


def test_each_batch_is_in_the_file_as_soon_as_its_step_ends(tmp_path: Path) -> None:
    node, bus = _recorder(tmp_path)
    for k in range(3 * BATCH_STEPS):
        bus.put(("clock", {"t": k / 100}))
        node.step(k / 100)
        written = (k + 1) - (k + 1) % BATCH_STEPS
        assert len(_read_back(tmp_path / "bus.jsonl")) == written
    node.stop()


def test_a_killed_bench_loses_at_most_the_unwritten_steps(tmp_path: Path) -> None:
    # A bench process records 103 steps of one sample each, then dies by SIGKILL: every
    # batch it wrote is in the file, which is all but the last few steps.
    script = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        from test_recording_recorder import _recorder
        node, bus = _recorder(Path({str(tmp_path)!r}))
        for k in range(103):
            bus.put(("clock", {{"t": k / 100}}))
            node.step(k / 100)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    # This module imports the tests' support module, which lives one folder up.
    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        str(p) for p in (REPO_ROOT / "src", here, here.parent))}
    proc = subprocess.run([sys.executable, "-c", script], env=env, timeout=60)
    assert proc.returncode == -signal.SIGKILL
    _assert_recorded(tmp_path / "bus.jsonl",
                     [("clock", {"t": k / 100}) for k in range(103 - 103 % BATCH_STEPS)])


class _Code(enum.IntEnum):
    READY = 3


def test_enums_numpy_scalars_and_big_ints_are_recorded(tmp_path: Path) -> None:
    node, bus = _recorder(tmp_path)
    samples: list[tuple[str, dict[str, Any]]] = [
        ("dut/event", {"t": k / 100, "code": _Code.READY}) for k in range(10)]
    samples += [("world/contact", {"t": 0.1 + k / 100, "clearance": np.float64(k / 7)})
                for k in range(10)]
    # orjson refuses ints beyond 64 bits: that payload goes through the standard library,
    # its NaN written as null like orjson's.
    samples += [("big", {"n": 1 << 70, "x": math.nan, "v": (1.5, -0.0)})]
    for k, s in enumerate(samples):
        bus.put(s)
        node.step(k / 100)
    node.stop()
    _assert_recorded(tmp_path / "bus.jsonl", samples)


def test_a_full_disk_is_named_with_the_file(tmp_path: Path) -> None:
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full on this machine")
    log = BusLogWriter(Path("/dev/full"))
    with pytest.raises(OSError, match="/dev/full: cannot write the bus recording"):
        log.write([("clock", {"t": 0.0})])
    log.close()
    log.close()
