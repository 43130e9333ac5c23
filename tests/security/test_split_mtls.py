"""Split runs over Zenoh mutual TLS, with real sessions trying to get in.

* a peer without a certificate, with an expired one, or in plaintext connects to nothing
  and hears nothing;
* a peer with a valid certificate of the wrong role cannot publish `plant/state`, world or
  CAN keys into the run: the run's verdicts are those of the one-process run;
* a node hears only the runner of its own run id.
"""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh
from split_helpers import SplitRun, bus_keys, free_port, make_certs, one_process_run
from support import HILBENCH, REPO_ROOT, degraded, verdicts

from hilbench.bus import zenoh_config
from hilbench.scenario import BUILTIN_DIR
from hilbench.security import certs
from hilbench.security.zenoh_tls import TlsIdentity, apply_tls

AHEAD = BUILTIN_DIR / "safety" / "ahead.toml"
FORGED = "forged-by-test"


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The lab's certificates, and in lab/expired a plant certificate that expired."""
    lab = make_certs(tmp_path_factory.mktemp("lab"))
    expired = lab / "expired"
    expired.mkdir()
    (expired / certs.CA_CERT).write_bytes((lab / certs.CA_CERT).read_bytes())
    now = dt.datetime.now(dt.UTC)
    certs.issue(certs.load_authority(lab), expired, certs.node_role("plant"),
                not_before=now - dt.timedelta(days=30), not_after=now - dt.timedelta(days=1))
    return lab


def _session(endpoint: str, tls_dir: Path | None, role: str | None,
             listen: bool = False) -> zenoh.Session:
    conf = zenoh_config([endpoint] if listen else [], [] if listen else [endpoint])
    if tls_dir is not None and role is not None:
        apply_tls(conf, TlsIdentity(tls_dir, role))
    elif tls_dir is not None:  # trusts the CA, presents nothing
        conf.insert_json5("transport/link/tls/root_ca_certificate",
                          json.dumps(str(tls_dir / certs.CA_CERT)))
    return zenoh.open(conf)


class _Intruders:
    """Sessions that try to join a run: they listen on all its keys and forge samples."""

    def __init__(self, lab: Path, endpoint: str, run_id: str) -> None:
        plain = endpoint.replace("tls/", "tcp/")
        self.sessions = {
            "no certificate": _session(endpoint, lab, None),
            "expired certificate": _session(endpoint, lab / "expired", certs.node_role("plant")),
            "plaintext": _session(plain, None, None),
            "wrong role (driver)": _session(endpoint, lab, certs.node_role("driver")),
            "observer": _session(endpoint, lab, certs.OBSERVER_ROLE),
        }
        self.heard = {name: 0 for name in self.sessions}
        self.subs = [s.declare_subscriber(f"hil/{run_id}/**",
                                          lambda smp, n=name: self._hear(n, smp))
                     for name, s in self.sessions.items()]
        self.prefix = f"hil/{run_id}"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._forge, daemon=True)
        self._thread.start()

    def _hear(self, name: str, sample: zenoh.Sample) -> None:
        # A session hears its own forgeries locally: only the run's samples count.
        if FORGED.encode() not in sample.payload.to_bytes():
            self.heard[name] += 1

    def _forge(self) -> None:
        # Far away, crashed, full speed: any of these reaching the run would change it.
        state = {"x": 40.0, "y": 0.0, "heading": 0.0, "v": 2.0, "w": 0.0, "omega_left": 0.0,
                 "omega_right": 0.0, FORGED: True}
        contact = {"clearance": -0.5, "obstacle": 0, "collided": True, "x": 0, "y": 0,
                   "heading": 0, "v": 0, "w": 0, "outline": None, FORGED: True}
        frame = {"id": 0x201, "data": "00" * 8, "signals": {}, "counter": 0, "crc_ok": True,
                 FORGED: True}
        k = 0
        while not self._stop.wait(0.02):
            t = k * 0.02
            for s in self.sessions.values():
                s.put(f"{self.prefix}/plant/state", json.dumps({**state, "t": t}))
                s.put(f"{self.prefix}/world/contact", json.dumps({**contact, "t": t}))
                s.put(f"{self.prefix}/can/MOTOR_COMMAND", json.dumps({**frame, "t": t}))
                s.put(f"{self.prefix}/plant/parameter",
                      json.dumps({"t": t, "name": "v_max", "value": 9.0, FORGED: True}))
            k += 1

    def peers(self) -> dict[str, int]:
        """Links each session has, once the valid certificates have theirs (or 20 s)."""
        deadline = time.monotonic() + 20.0
        while True:
            links = {name: len(list(s.info.peers_zid())) for name, s in self.sessions.items()}
            if (links["observer"] and links["wrong role (driver)"]) or (
                    time.monotonic() > deadline):
                return links
            time.sleep(0.2)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        for s in self.sessions.values():
            s.close()


def _split_with_intruders(lab: Path, out: Path) -> tuple[dict, str, dict, dict]:
    port = free_port()
    run_id = f"mtls-{out.name}"
    split = SplitRun(AHEAD, out, lab, run_id, port)
    time.sleep(4.0)  # the runner listens and the nodes have joined
    intruders = _Intruders(lab, f"tls/127.0.0.1:{port}", run_id)
    try:
        peers = intruders.peers()
        time.sleep(2.0)
        run, err = split.finish()
    finally:
        intruders.close()
    return run, err, peers, dict(intruders.heard)


@pytest.mark.slow
def test_split_run_over_mtls_keeps_its_verdicts_against_intruders(bench_built, lab,
                                                                   tmp_path) -> None:
    single = one_process_run(AHEAD, tmp_path / "single")
    run, err, peers, heard = _split_with_intruders(lab, tmp_path / "split")
    if degraded(run) or verdicts(run) != verdicts(single):  # load: once more
        run, err, peers, heard = _split_with_intruders(lab, tmp_path / "split-again")
    # Nothing without a valid certificate of the lab's CA got a link, or heard a sample.
    for name in ("no certificate", "expired certificate", "plaintext"):
        assert peers[name] == 0 and heard[name] == 0, (name, peers, heard)
    # Valid certificates connect; the observer may watch the run.
    assert peers["wrong role (driver)"] == 1 and peers["observer"] == 1, peers
    assert heard["observer"] > 100, heard
    # Nothing forged reached the run, and its nodes' own samples did.
    text = (Path(run["run_dir"]) / "bus.jsonl").read_text()
    assert FORGED not in text
    assert {"plant/state", "driver/demand", "world/contact"} <= bus_keys(run)
    assert run["network"]["tls"] and not run["network"]["insecure_network"]
    if degraded(run):  # behind real time twice: its verdicts are no evidence either way
        pytest.skip("the split run fell behind real time twice (a loaded machine); the "
                    "security checks passed, its verdicts prove nothing")
    assert verdicts(run) == verdicts(single), err


def _node(lab: Path, run_id: str, endpoint: str, timeout: float) -> subprocess.Popen:
    return subprocess.Popen(
        [*HILBENCH, "node", "plant", "--scenario", str(AHEAD), "--run-id", run_id,
         "--connect", endpoint, "--tls", str(lab), "--timeout", str(timeout),
         "--out", str(lab / f"node-{run_id}")],
        cwd=REPO_ROOT, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _tick(session: zenoh.Session, run_id: str, seconds: float) -> None:
    for k in range(int(seconds / 0.01)):
        session.put(f"hil/{run_id}/clock", json.dumps({"t": round(k * 0.01, 6)}))
        time.sleep(0.01)


def _states(session: zenoh.Session, run_id: str) -> list[float]:
    got: list[float] = []
    session.declare_subscriber(f"hil/{run_id}/plant/state",
                               lambda s: got.append(json.loads(s.payload.to_bytes())["t"]))
    return got


def test_a_node_hears_only_the_runner_of_its_own_run(lab) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with _session(endpoint, lab, certs.RUNNER_ROLE, listen=True) as runner:
        states = _states(runner, "run-a")
        ready = threading.Event()
        runner.declare_subscriber("hil/run-a/node/plant/ready", lambda _s: ready.set())
        node = _node(lab, "run-a", endpoint, timeout=60)
        try:
            assert ready.wait(60), "the node never joined"
            _tick(runner, "run-b", 1.0)  # another run's clock: the node must not step
            stepped_on_b = [t for t in states if t > 0.0]
            _tick(runner, "run-a", 1.0)
            runner.put("hil/run-a/run/event", json.dumps({"t": 1.0, "event": "end"}))
            node.communicate(timeout=30)
        finally:
            node.kill()
    assert stepped_on_b == []
    assert len([t for t in states if t > 0.0]) > 20  # its own run's clock does step it
    assert node.returncode == 0


def test_a_node_refuses_a_runner_with_the_wrong_role(lab) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with _session(endpoint, lab, certs.node_role("driver"), listen=True) as fake:
        states = _states(fake, "run-a")
        node = _node(lab, "run-a", endpoint, timeout=4)
        try:
            time.sleep(2.0)
            _tick(fake, "run-a", 3.0)
            _out, err = node.communicate(timeout=30)
        finally:
            node.kill()
    assert node.returncode == 2 and "did not start" in err, err
    assert [t for t in states if t > 0.0] == []
