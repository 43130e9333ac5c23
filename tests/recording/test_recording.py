"""Recordings read back with the tools' own readers: pymavlink for .tlog, mcap for MCAP."""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from pymavlink import mavutil

from hilbench.protocol.ultrasonic import NOTHING_IN_RANGE_CM, UltrasonicEncoder, distance_to_cm
from hilbench.recording import TlogWriter, export_mcap, export_tlog
from hilbench.recording.bus_log import BusLogWriter, iter_samples, load_series
from hilbench.recording.mcap_export import schema_for


def read_tlog(path: Path) -> list[tuple[float, object]]:
    """(timestamp, message) pairs as pymavlink's tlog reader gives them."""
    conn = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := conn.recv_match()) is not None:
        out.append((msg._timestamp, msg))
    return out


def _stream(scans: int = 5) -> list[tuple[float, bytes]]:
    enc = UltrasonicEncoder()
    chunks = [(0.0, enc.heartbeat())]
    for k in range(scans):
        t = 0.05 * (k + 1)
        chunks.append((t, enc.scan(round(t * 1000), [0.3 + 0.1 * i for i in range(12)])))
    return chunks


# --- TlogWriter ---------------------------------------------------------------------------

def test_tlog_of_a_stream_split_anywhere_reads_back_whole(tmp_path: Path) -> None:
    chunks = _stream()
    data = b"".join(b for _, b in chunks)
    rng = np.random.default_rng(3)
    cuts = sorted(rng.choice(np.arange(1, len(data)), size=40, replace=False))
    path = tmp_path / "split.tlog"
    with TlogWriter(path) as tlog:
        for i, (a, b) in enumerate(zip([0, *cuts], [*cuts, len(data)], strict=True)):
            tlog.write(0.001 * i, data[a:b])
    msgs = read_tlog(path)
    assert [m.get_type() for _, m in msgs] == ["HEARTBEAT"] + ["DISTANCE_SENSOR"] * 60
    cm = [m.current_distance for _, m in msgs[1:13]]
    assert cm == [distance_to_cm(0.3 + 0.1 * i) for i in range(12)]
    stamps = [t for t, _ in msgs]
    assert stamps == sorted(stamps) and stamps[-1] <= 0.001 * 40 + 1e-9


def test_tlog_stamps_each_message_with_the_write_that_completed_it(tmp_path: Path) -> None:
    enc = UltrasonicEncoder()
    hb = enc.heartbeat()
    path = tmp_path / "t.tlog"
    with TlogWriter(path, epoch_s=1_700_000_000.0) as tlog:
        assert tlog.write(1.0, hb[:5]) == 0
        assert tlog.write(2.5, hb[5:] + hb) == 2
    raw = path.read_bytes()
    (first,) = struct.unpack(">Q", raw[:8])
    assert first == 1_700_000_002_500_000  # microseconds, big-endian, epoch added
    assert [round(t, 3) for t, _ in read_tlog(path)] == [1_700_000_002.5] * 2


def test_tlog_epoch_can_be_asked_at_the_first_write(tmp_path: Path) -> None:
    epoch = {"now": 5.0}
    with TlogWriter(tmp_path / "e.tlog", epoch_s=lambda: epoch["now"]) as tlog:
        epoch["now"] = 1000.0  # the clock starts after the writer was made
        tlog.write(0.5, UltrasonicEncoder().heartbeat())
    assert [t for t, _ in read_tlog(tmp_path / "e.tlog")] == [1000.5]


def test_tlog_skips_garbage_between_messages(tmp_path: Path) -> None:
    chunks = _stream(2)
    path = tmp_path / "g.tlog"
    with TlogWriter(path) as tlog:
        for t, b in chunks:
            tlog.write(t, b"\x00\x17garbage\xfd\x01" + b)
        assert tlog.messages == 25
        assert tlog.bad_bytes > 0
    assert len(read_tlog(path)) == 25


def test_tlog_rejects_a_bad_timestamp(tmp_path: Path) -> None:
    with TlogWriter(tmp_path / "x.tlog") as tlog, pytest.raises(ValueError, match="timestamp"):
        tlog.write(-1.0, b"")


# --- from a recorded run ------------------------------------------------------------------

def _a_run(out: Path, name: str) -> Path:
    return next(p for p in (out / "runs").iterdir() if p.name.startswith(name))


@pytest.mark.slow
def test_exported_tlog_carries_every_recorded_scan(runs_out: Path,
                                                   tmp_path: Path) -> None:
    run = _a_run(runs_out, "slalom")
    scans = load_series(run)["sonar/scan"]
    path = export_tlog(run, tmp_path / "u.tlog")
    msgs = read_tlog(path)
    sensors = [m for _, m in msgs if m.get_type() == "DISTANCE_SENSOR"]
    beats = [m for _, m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(sensors) == 12 * len(scans)
    assert len(beats) == int(scans[-1]["t"]) + 1  # one a second from t = 0
    for k, scan in enumerate(scans):
        got = [m.current_distance for m in sensors[12 * k:12 * k + 12]]
        want = [NOTHING_IN_RANGE_CM if d is None else distance_to_cm(d) for d in scan["d"]]
        assert got == want  # re-encoded from the bus's values: exactly those
        assert sensors[12 * k].time_boot_ms == round(scan["t"] * 1000)


@pytest.mark.slow
def test_mcap_has_a_channel_per_key_and_every_sample(runs_out: Path,
                                                     tmp_path: Path) -> None:
    run = _a_run(runs_out, "crash")
    samples = list(iter_samples(run))
    path = export_mcap(run, tmp_path / "bus.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {"/hil/" + k for k, _ in samples}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            assert json.loads(schema.data)["type"] == "object"
        got = [(c.topic[len("/hil/"):], json.loads(m.data), m.log_time)
               for _, c, m in reader.iter_messages(log_time_order=False)]
    assert [(k, p) for k, p, _ in got] == samples
    for _, p, log_time in got:
        if "t" in p:
            assert log_time == max(0, round(p["t"] * 1e9))
    outlines = [p["outline"] for k, p, _ in got if k == "world/contact" and p["outline"]]
    assert outlines  # the collision's outlines survive the trip


def test_schema_admits_optional_and_nullable_fields() -> None:
    schema = schema_for([{"t": 0.0, "d": [None, 1.0], "outline": None},
                         {"t": 0.1, "d": [2.0, None], "outline": [[0.0, 1.0]], "x": "a"}])
    props = schema["properties"]
    assert props["d"]["items"]["type"] == ["null", "number"]
    assert props["outline"]["type"] == ["array", "null"]
    assert props["x"] == {"type": "string"}


def test_bus_log_skips_only_a_torn_last_line(tmp_path: Path) -> None:
    (tmp_path / "bus.jsonl").write_text('{"key":"clock","p":{"t":0}}\n{"key":"clo')
    assert list(iter_samples(tmp_path)) == [("clock", {"t": 0})]
    (tmp_path / "bus.jsonl").write_text('{"key":"clock"\n{"key":"clock","p":{"t":0}}\n')
    with pytest.raises(ValueError, match=r"bus.jsonl:1"):
        list(iter_samples(tmp_path))


def _recording(tmp_path: Path, rows: list[tuple[str, object]]) -> list[str]:
    """tmp_path/bus.jsonl written by the recorder's own writer; its lines."""
    writer = BusLogWriter(tmp_path / "bus.jsonl")
    writer.write(rows)
    writer.close()
    return (tmp_path / "bus.jsonl").read_text().splitlines(keepends=True)


_ROWS = [("clock", {"t": 0.0}), ("plant/state", {"t": 0.0, "v": 0.0}),
         ("sonar/scan", {"t": 0.0, "d": [None, 1.5]}), ("plant/state", {"t": 0.01, "v": 0.1}),
         ("driver/demand", {"t": 0.01, "v_d": 0.4}), ("plant/state", {"t": 0.02, "v": 0.2}),
         ('odd "key"\\', {"t": 0.02}), ("plant/state", {"t": 0.03, "v": float("nan")})]


def test_bus_log_with_keys_reads_just_those_keys_in_order(tmp_path: Path) -> None:
    _recording(tmp_path, _ROWS)
    everything = load_series(tmp_path)
    keys = ("plant/state", "driver/demand", 'odd "key"\\')
    assert load_series(tmp_path, keys) == {k: everything[k] for k in keys}
    assert list(iter_samples(tmp_path, ["plant/state"])) == [
        (k, p) for k, p in iter_samples(tmp_path) if k == "plant/state"]
    assert load_series(tmp_path, ["plant/state"])["plant/state"][-1]["v"] is None  # NaN


def test_bus_log_with_keys_skips_other_keys_lines_unparsed(tmp_path: Path) -> None:
    lines = _recording(tmp_path, _ROWS)
    junk = [*lines[:3], '{"key":"sonar/scan","p":{"t":0.0,"d":[1.0,\n', *lines[3:]]
    (tmp_path / "bus.jsonl").write_text("".join(junk))
    assert len(load_series(tmp_path, ["plant/state"])["plant/state"]) == 4
    with pytest.raises(ValueError, match=r"bus.jsonl:4: not a recorder line"):
        load_series(tmp_path)  # without keys every line is read, as before
    junk[3] = '{"key":"plant/state","p":{"t":0.0,"v":\n'
    (tmp_path / "bus.jsonl").write_text("".join(junk))
    with pytest.raises(ValueError, match=r"bus.jsonl:4: not a recorder line"):
        load_series(tmp_path, ["plant/state"])
    assert load_series(tmp_path, ["driver/demand"])["driver/demand"] == [{"t": 0.01, "v_d": 0.4}]


def test_bus_log_with_keys_reads_lines_in_other_forms_and_skips_a_torn_last_one(
        tmp_path: Path) -> None:
    lines = _recording(tmp_path, _ROWS[:2])
    other = ['{"p": {"t": 0.5, "v": Infinity}, "key": "plant/state"}\n',  # another writer's
             '\n', '{"key":"plant\\/state","p":{"t":0.6}}\n']  # an escaped key
    (tmp_path / "bus.jsonl").write_text("".join(lines + other) + '{"key":"plant/state","p":{"t"')
    assert load_series(tmp_path, ["plant/state"])["plant/state"] == [
        {"t": 0.0, "v": 0.0}, {"t": 0.5, "v": float("inf")}, {"t": 0.6}]
    (tmp_path / "bus.jsonl").write_text("".join(lines) + "not json at all\n")
    with pytest.raises(ValueError, match=r"bus.jsonl:3: not a recorder line"):
        load_series(tmp_path, ["clock"])  # a line in no known form is always parsed


@pytest.mark.slow
def test_the_runs_own_tlog_holds_what_went_down_the_line(runs_out: Path) -> None:
    # The emulator tees its bytes into runs/<run>/ultrasonic.tlog during the run.
    run = _a_run(runs_out, "slalom")
    scans = load_series(run)["sonar/scan"]
    msgs = read_tlog(run / "ultrasonic.tlog")
    sensors = [(t, m) for t, m in msgs if m.get_type() == "DISTANCE_SENSOR"]
    assert len(sensors) == 12 * len(scans)
    got = [m.current_distance for _, m in sensors]
    want = [NOTHING_IN_RANGE_CM if d is None else distance_to_cm(d)
            for s in scans for d in s["d"]]
    # The bus carries distances rounded to 0.1 mm, the line the exact ones: a reading on
    # a centimetre boundary may round the other way, never further.
    assert all(abs(a - b) <= 1 for a, b in zip(got, want, strict=True))
    assert sum(a != b for a, b in zip(got, want, strict=True)) <= 0.01 * len(got)
    # Stamped on the wall clock (real dates for tools), in sim-time order.
    stamps = [t for t, _ in sensors]
    assert stamps == sorted(stamps) and stamps[0] > 1.6e9
    assert stamps[-1] - stamps[0] == pytest.approx(scans[-1]["t"] - scans[0]["t"], abs=0.01)


@pytest.mark.slow
def test_mavlogdump_reads_the_tlog(runs_out: Path) -> None:
    import shutil
    import subprocess

    tool = shutil.which("mavlogdump.py")
    if tool is None:
        pytest.skip("pymavlink's mavlogdump.py is not on PATH")
    run = _a_run(runs_out, "slalom")
    done = subprocess.run([sys.executable, tool, "--types", "HEARTBEAT",
                           str(run / "ultrasonic.tlog")], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    beats = [line for line in done.stdout.splitlines() if "HEARTBEAT" in line]
    assert len(beats) == pytest.approx(load_series(run)["sonar/scan"][-1]["t"], abs=1.5)
