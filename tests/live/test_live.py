"""The live view (`--live`, src/hilbench/live): a real Foxglove WebSocket client against
real runs, and the recordings and verdicts those runs leave.

The client (hilbench.live.client) is `websockets` speaking `foxglove.sdk.v1` and decoding
every message with the schema its channel advertised (protobuf FileDescriptorSets for
Foxglove's types). The scenario is the fault scenario of a person walking across the
chair's path: it moves an obstacle, switches a fault on, and ends in a collision after
6.5 s of sim time, so every kind of message shows up in a short run.
"""

from __future__ import annotations

import base64
import json
import math
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
from support import HILBENCH, REPO_ROOT

from hilbench.live import topics as tp
from hilbench.live.client import SUBPROTOCOL, LiveClient, Received, protobuf_decoder
from hilbench.recording.bus_log import iter_samples
from hilbench.scenario import BUILTIN_DIR
from hilbench.world.ring import default_ring

CROSSING = BUILTIN_DIR / "faults" / "world_crossing.toml"
RECORDINGS = ("bus.jsonl", "can.log", "ultrasonic.tlog")
PACE = 1.0
LIVE_LINE = "live: Foxglove WebSocket on "


@pytest.fixture(scope="module")
def lockstep_built(bench_built: Path) -> Path:
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "src/hilbench/lockstep")], check=True)
    return bench_built


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*HILBENCH, *args], capture_output=True, text=True, timeout=300,
                          cwd=REPO_ROOT)


def _record(out: Path) -> dict:
    (run,) = json.loads((out / "results.json").read_text())["runs"]
    return run


def _verdicts(run: dict) -> dict[str, bool]:
    return {v["name"]: v["passed"] for v in run["verdicts"]}


def _run_dir(out: Path) -> Path:
    (d,) = (out / "runs").iterdir()
    return d


class LiveRun:
    """`hilbench ARGS --live 0` in the background; `url` once its server is up."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([*HILBENCH, *args, "--live", "0"], cwd=REPO_ROOT,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.stderr: list[str] = []
        self._url = threading.Event()
        self.url = ""
        threading.Thread(target=self._read, daemon=True).start()
        assert self._url.wait(60), "".join(self.stderr)

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr.append(line)
            if LIVE_LINE in line and not self.url:
                self.url = line.split(LIVE_LINE, 1)[1].split()[0]
                self._url.set()

    def wait(self) -> int:
        try:
            rc = self.proc.wait(timeout=300)
        finally:
            self.proc.kill()
        assert self.proc.stdout is not None
        self.stdout = self.proc.stdout.read()
        return rc


def _wait_for(pred, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.02)


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _angle_diff(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


@pytest.fixture(scope="module")
def baseline(lockstep_built, tmp_path_factory) -> Path:
    """The crossing in lockstep without --live: the recordings every live run must match."""
    out = tmp_path_factory.mktemp("baseline")
    proc = _run("run", str(CROSSING), "--clock", "lockstep", "--out", str(out))
    assert proc.returncode in (0, 1), proc.stderr
    return out


@pytest.fixture(scope="module")
def watched(baseline, tmp_path_factory) -> dict:
    """The same run with --live --pace 1 and three clients: one from the start to the end,
    one that leaves mid-run, one that comes late."""
    out = tmp_path_factory.mktemp("live")
    run = LiveRun("run", str(CROSSING), "--clock", "lockstep", "--pace", str(PACE),
                  "--out", str(out))
    full = LiveClient(run.url)
    leaver = LiveClient(run.url, keep=True)
    full_thread = full.start()
    leaving = leaver.start()
    _wait_for(lambda: full.connected.is_set() and leaver.connected.is_set())
    # The leaver goes once it has seen 1.5 s of sim time; the late client comes a second
    # of wall time later (by wall time: a client decoding everything on a loaded machine
    # can fall behind the run, and the run must not be over before the late one is in).
    _wait_for(lambda: any(t > 1.5e9 for t in list(leaver.times_ns)))
    leaver.stop.set()
    time.sleep(1.0)
    late = LiveClient(run.url)
    late_thread = late.start()
    leaving.join(10)
    rc = run.wait()
    # Both end when the server closes, once they have read what it sent.
    full_thread.join(30)
    late_thread.join(30)
    return {"out": out, "rc": rc, "full": full, "leaver": leaver, "late": late, "run": run}


def test_live_recordings_and_verdicts_are_those_of_a_run_without_live(baseline,
                                                                       watched) -> None:
    out = watched["out"]
    assert watched["rc"] == 1, "".join(watched["run"].stderr)  # the reference collides
    for name in RECORDINGS:
        a, b = _run_dir(baseline) / name, _run_dir(out) / name
        assert a.read_bytes() == b.read_bytes(), f"{name} differs with --live and clients"
    assert _verdicts(_record(out)) == _verdicts(_record(baseline))
    assert _record(out)["timing"]["pace"] == PACE


def test_pace_holds_virtual_time_to_x_times_the_wall_clock(watched) -> None:
    rec = _record(watched["out"])
    assert rec["wall_s"] >= rec["sim_s"] / PACE
    # Seen from the client: the server's time broadcasts never run ahead of PACE x wall.
    full: LiveClient = watched["full"]
    assert full.times_ns and full.first_wall is not None and full.last_wall is not None
    sim_span = (max(full.times_ns) - min(full.times_ns)) / 1e9
    assert sim_span <= PACE * (full.last_wall - full.first_wall) + PACE * 0.3


def test_client_gets_server_info_channels_and_every_kind_of_message(watched) -> None:
    full: LiveClient = watched["full"]
    assert full.error is None
    assert full.subprotocol == SUBPROTOCOL
    assert full.server_info is not None and "time" in full.server_info["capabilities"]
    schemas = {c.topic: (c.schema_name, c.encoding) for c in full.channels.values()}
    assert schemas[tp.SCENE] == ("foxglove.SceneUpdate", "protobuf")
    assert schemas[tp.TRANSFORMS] == ("foxglove.FrameTransform", "protobuf")
    assert schemas[tp.TRAIL] == ("foxglove.PosesInFrame", "protobuf")
    assert schemas[tp.SONAR] == ("foxglove.LaserScan", "protobuf")
    assert schemas[tp.EVENTS] == ("foxglove.Log", "protobuf")
    assert schemas["/hil/plant/state"][1] == "json"
    received = set(full.counts)
    for topic in (tp.SCENE, tp.TRANSFORMS, tp.TRAIL, tp.SONAR, tp.EVENTS, tp.VERDICTS,
                  "/hil/plant/state", "/hil/driver/demand", "/hil/can/MOTOR_COMMAND",
                  "/hil/can/CONTROLLER_STATUS", "/hil/world/contact", "/hil/faults/event"):
        assert topic in received, f"nothing decoded on {topic}: {dict(full.counts)}"
    # Time is the run's sim time: the broadcasts rise to the run's end.
    times = full.times_ns
    assert times == sorted(times)
    assert max(times) / 1e9 == pytest.approx(_record(watched["out"])["sim_s"], abs=0.05)


def test_chair_pose_moves_as_in_bus_jsonl(watched) -> None:
    full: LiveClient = watched["full"]
    states = {round(p["t"] * 1e9): p for k, p in iter_samples(_run_dir(watched["out"]))
              if k == "plant/state"}
    tfs = full.of(tp.TRANSFORMS)
    assert len(tfs) >= 20
    for m in tfs:
        s = states[m.log_time_ns]
        tf = m.message
        assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "chair")
        assert tf.translation.x == s["x"] and tf.translation.y == s["y"]
        assert _angle_diff(_yaw(tf.rotation), s["heading"]) < 1e-9
    xs = [m.message.translation.x for m in tfs]
    assert xs == sorted(xs) and xs[-1] - xs[0] > 1.0  # driving forward, as recorded
    # The raw JSON channel carries the recorded samples themselves, in order.
    raw = [m.message for m in full.of("/hil/plant/state")]
    recorded = list(states.values())
    first = recorded.index(raw[0])
    assert raw == recorded[first:first + len(raw)]


def test_sonar_ranges_and_cones_follow_the_scans(watched) -> None:
    full: LiveClient = watched["full"]
    scans = {round(p["t"] * 1e9): p["d"] for k, p in iter_samples(_run_dir(watched["out"]))
             if k == "sonar/scan"}
    ring = default_ring()
    mounts = [math.hypot(s.x, s.y) for s in ring]
    lasers = full.of(tp.SONAR)
    assert lasers
    seen_echo = False
    for m in lasers:
        d = scans[m.log_time_ns]
        ranges = list(m.message.ranges)
        assert len(ranges) == 12
        for r, mount, reading in zip(ranges, mounts, d, strict=True):
            if reading is None:
                assert math.isinf(r)
            else:
                seen_echo = True
                assert r - mount == pytest.approx(reading, abs=1e-9)
    assert seen_echo
    entities = _entities(full.of(tp.SCENE))
    assert {"chair", "sonar", "nearest"} <= set(entities)
    cones = entities["sonar"][-1].triangles
    assert len(cones) == 12


def _entities(messages: list[Received]) -> dict[str, list]:
    out: dict[str, list] = {}
    for m in messages:
        for e in m.message.entities:
            out.setdefault(e.id, []).append(e)
    return out


def test_walker_moves_and_faults_verdicts_and_collision_are_shown(watched) -> None:
    full: LiveClient = watched["full"]
    entities = _entities(full.of(tp.SCENE))
    walker = [(e.cylinders[0].pose.position.x, e.cylinders[0].pose.position.y)
              for e in entities.get("obstacle/0", [])]
    assert len(set(walker)) >= 3, "the crossing person should be seen walking"
    logs = [m.message.message for m in full.of(tp.EVENTS)]
    assert any("fault world_crossing:world starts" in line for line in logs), logs
    assert any("placed obstacle 0" in line for line in logs), logs
    assert any(line.startswith("verdict collision: FAIL") for line in logs), logs
    assert any("COLLISION" in e.texts[0].text for e in entities["nearest"])
    (verdicts,) = [m.message for m in full.of(tp.VERDICTS)]
    assert {v["name"]: v["passed"] for v in verdicts["verdicts"]} == \
        _verdicts(_record(watched["out"]))
    trail = full.of(tp.TRAIL)[-1].message
    assert trail.frame_id == "world" and len(trail.poses) >= 30


def test_client_leaving_mid_run_and_one_coming_late(watched) -> None:
    leaver: LiveClient = watched["leaver"]
    late: LiveClient = watched["late"]
    sim_end = _record(watched["out"])["sim_s"]
    assert leaver.messages and max(m.log_time_ns for m in leaver.messages) < (sim_end - 1) * 1e9
    assert late.error is None and late.messages
    assert min(m.log_time_ns for m in late.of(tp.TRANSFORMS)) > 1.4e9  # came late
    # ... and still got the whole trail so far and the world as it is.
    trail = late.of(tp.TRAIL)[0].message
    assert (trail.poses[0].position.x, trail.poses[0].position.y) == (0.0, 0.0)
    assert len(trail.poses) >= 10  # a point every 0.1 s of the 1.4 s and more it missed
    assert "obstacle/0" in _entities(late.of(tp.SCENE))
    assert late.of(tp.VERDICTS)


def test_replay_live_plays_the_recorded_run_through_the_server(watched, tmp_path) -> None:
    out = tmp_path / "replay"
    run = LiveRun("replay", str(_run_dir(watched["out"])), "--clock", "lockstep",
                  "--pace", "4", "--out", str(out))
    client = LiveClient(run.url)
    thread = client.start()
    rc = run.wait()
    thread.join(30)  # it ends when the server closes, once it has read what was sent
    assert rc in (0, 1), "".join(run.stderr)
    states = {round(p["t"] * 1e9): (p["x"], p["y"]) for k, p in iter_samples(_run_dir(out))
              if k == "plant/state"}
    tfs = client.of(tp.TRANSFORMS)
    assert len(tfs) >= 10
    assert all(states[m.log_time_ns] == (m.message.translation.x, m.message.translation.y)
               for m in tfs)
    assert client.of(tp.VERDICTS)


def test_real_time_verdicts_are_unchanged_by_live_clients(bench_built, tmp_path) -> None:
    plain = _run("run", str(CROSSING), "--out", str(tmp_path / "plain"), "--repeat-degraded", "2")
    assert plain.returncode in (0, 1), plain.stderr
    run = LiveRun("run", str(CROSSING), "--out", str(tmp_path / "live"), "--repeat-degraded", "2")
    leaver, late = LiveClient(run.url, keep=False), LiveClient(run.url, keep=False)
    leaving = leaver.start()
    _wait_for(lambda: any(t > 1.0e9 for t in list(leaver.times_ns)))
    leaver.stop.set()
    leaving.join(10)
    time.sleep(1.5)  # the run goes on with nobody watching, then the late client comes
    late_thread = late.start()
    rc = run.wait()
    late_thread.join(10)
    assert rc in (0, 1), "".join(run.stderr)
    records = [_record(tmp_path / "plain"), _record(tmp_path / "live")]
    if any(r["timing"]["degraded"] for r in records):
        pytest.skip("a real-time run fell behind real time (load): its verdicts prove nothing")
    assert _verdicts(records[1]) == _verdicts(records[0])
    assert late.counts[tp.TRANSFORMS] > 0 and leaver.counts[tp.TRANSFORMS] > 0


def test_bad_live_options_exit_2(bench_built, tmp_path) -> None:
    proc = _run("run", str(CROSSING), "--pace", "2", "--out", str(tmp_path))
    assert proc.returncode == 2 and "--pace 2: only with --clock lockstep" in proc.stderr
    proc = _run("run", str(CROSSING), "--live", "70000", "--out", str(tmp_path))
    assert proc.returncode == 2 and "give a TCP port" in proc.stderr
    proc = _run("run", str(CROSSING), "--clock", "lockstep", "--pace", "0", "--out",
                str(tmp_path))
    assert proc.returncode == 2 and "give a factor > 0" in proc.stderr
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = _run("run", str(CROSSING), "--live", str(port), "--out", str(tmp_path))
    assert proc.returncode == 2, proc.stderr
    assert f"--live {port}: cannot serve on 127.0.0.1:{port}" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_shipped_layout_is_the_generated_one_and_names_only_served_topics() -> None:
    from hilbench.live.layout import layout_json
    from hilbench.live.server import LiveServer
    from hilbench.resources import LIVE_LAYOUT_PATH

    assert LIVE_LAYOUT_PATH.read_text() == layout_json(), (
        "regenerate: python -m hilbench.live.layout > src/hilbench/live/layout.json")
    with LiveServer(port=0) as server:
        client = LiveClient(server.url, seconds=1.0)
        client.run()
    served = {c.topic for c in client.channels.values()}
    named = set()

    def walk(node) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k in ("value", "topicPath", "topicToRender") and isinstance(v, str):
                    named.add(v.split(".", 1)[0])
                elif k == "topics" and isinstance(v, dict):
                    named.update(v)
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(json.loads(LIVE_LAYOUT_PATH.read_text()))
    assert named and named <= served, named - served


def test_laser_scan_decodes_with_foxglove_schema() -> None:
    from foxglove.messages import LaserScan

    from hilbench.live.scene import sonar_scan

    ring = default_ring()
    readings = [0.5, None, *[1.0] * 10]
    msg = sonar_scan(ring, readings, 1.25)
    schema = LaserScan.get_schema()
    decoded = protobuf_decoder(schema.name, base64.b64encode(schema.data).decode())(
        msg.encode())
    assert decoded.frame_id == "chair"
    assert (decoded.timestamp.seconds, decoded.timestamp.nanos) == (1, 250_000_000)
    assert decoded.ranges[0] == pytest.approx(0.55 + 0.5)  # the front sensor: 0.55 m out
    assert math.isinf(decoded.ranges[1])
    assert decoded.end_angle - decoded.start_angle == pytest.approx(math.radians(330))



def test_live_binds_to_loopback_unless_zenoh_listens_beyond_it() -> None:
    from hilbench.live.server import LOOPBACK, live_host

    assert live_host([]) == LOOPBACK
    assert live_host(["tcp/127.0.0.1:7447", "tcp/localhost:7448"]) == LOOPBACK
    assert live_host(["tcp/0.0.0.0:7447"]) == "0.0.0.0"
    assert live_host(["tcp/[::]:7447"]) == "::"
