"""Lockstep: the timer test DUT on virtual time, refusals, determinism of runs.

The timer DUT (tests/lockstep/timer_dut.c) is driven only by its own timerfd
and wait timeouts, so on virtual time its output must be its schedule to the
millisecond, and on real time the same sequence of events.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support import REPO_ROOT

from hilbench.lockstep import LockstepClock, LockstepError
from hilbench.lockstep import page as pg
from hilbench.scenario import BUILTIN_DIR

BUILD = REPO_ROOT / "src" / "hilbench" / "lockstep" / "build"
TIMER_DUT = BUILD / "timer-dut"
WAITS = ("poll", "ppoll", "select", "epoll")


@pytest.fixture(scope="session")
def lockstep_built() -> Path:
    """The preload and the timer test DUTs, built if needed."""
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "src/hilbench/lockstep")], check=True)
    return BUILD


def expected_schedule(ticks: int, period: int = 30, timeout: int = 20, nap: int = 5) -> list[str]:
    """What timer_dut.c must print on an ideal clock (an independent model of its loop)."""
    out, now, next_tick, seen = [], 0, period, 0
    while seen < ticks:
        wake = now + timeout
        if next_tick <= wake:
            now = next_tick
            n = 1
            next_tick += period
            seen += n
            out.append(f"{now} tick {seen} x{n}")
            if seen % 4 == 0:
                now += nap
                out.append(f"{now} nap")
        else:
            now = wake
            out.append(f"{now} timeout")
    out.append(f"{now} done next_in_ms={next_tick - now}")
    return out


def run_virtual(tmp: Path, argv: list[str], until_s: float = 5.0,
                **clock_args: float) -> tuple[subprocess.CompletedProcess[str], LockstepClock]:
    clock = LockstepClock(tmp / "ls", **clock_args)
    proc = subprocess.Popen(argv, env=clock.child_env(os.environ), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        clock.adopt_dut(proc)
        clock.start()
        clock.wait_until(until_s)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        clock.close()
    return subprocess.CompletedProcess(argv, proc.returncode, out, err), clock


def kinds(lines: list[str]) -> list[str]:
    return [" ".join(w for w in line.split()[1:] if not w.startswith("next_in_ms"))
            for line in lines]


def test_model_of_the_timer_dut_is_not_trivial() -> None:
    s = expected_schedule(8)
    assert s[:4] == ["20 timeout", "30 tick 1 x1", "50 timeout", "60 tick 2 x1"]
    assert "125 nap" in s and s[-1] == "245 done next_in_ms=25"


@pytest.mark.parametrize("wait", WAITS)
def test_timer_dut_on_virtual_time_keeps_its_schedule_exactly(lockstep_built, tmp_path, wait):
    done, clock = run_virtual(tmp_path, [str(TIMER_DUT), "--wait", wait, "--ticks", "12"])
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == expected_schedule(12)
    assert clock.now() == 5.0  # time went on to the requested instant after the DUT exited


def test_timer_dut_on_real_time_does_the_same_things(lockstep_built) -> None:
    # Real time is the reference behaviour; it jitters, so only the sequence is compared.
    done = subprocess.run([str(TIMER_DUT), "--wait", "poll", "--ticks", "8"],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stderr
    assert kinds(done.stdout.splitlines()) == kinds(expected_schedule(8))


def test_virtual_time_runs_far_faster_than_the_dut_schedule(lockstep_built, tmp_path) -> None:
    # 200 ticks of 30 ms = 6 s of the DUT's time; in lockstep it takes a fraction of that,
    # so finishing within the communicate() timeout at all shows time was not paced.
    done, clock = run_virtual(tmp_path, [str(TIMER_DUT), "--ticks", "200"], until_s=7.0)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == expected_schedule(200)
    assert clock.describe()["dut_waits"] >= 200


def test_static_binary_is_refused_not_mixed(lockstep_built, tmp_path) -> None:
    with pytest.raises(LockstepError, match=r"never attached.*static binary"):
        run_virtual(tmp_path, [str(BUILD / "timer-dut-static"), "--ticks", "1000"],
                    handshake_timeout_s=1.0)


def test_dut_that_never_waits_is_refused(lockstep_built, tmp_path) -> None:
    # A busy loop in the shell itself: it attaches (the preload loads) but never blocks.
    with pytest.raises(LockstepError, match="never blocked in an interposed wait"):
        run_virtual(tmp_path, ["/bin/sh", "-c", "while :; do :; done"], handshake_timeout_s=1.0)


def test_second_process_waiting_on_real_time_is_reported(lockstep_built, tmp_path) -> None:
    # Python as the DUT: the parent sleeps on virtual time, its forked child on real time.
    code = ("import os, time\n"
            "pid = os.fork()\n"
            "if pid == 0:\n    time.sleep(0.01)\n    os._exit(0)\n"
            "time.sleep(1.5)\nos.waitpid(pid, 0)\nprint('parent done')\n")
    clock = LockstepClock(tmp_path / "ls")
    proc = subprocess.Popen([sys.executable, "-c", code], env=clock.child_env(os.environ),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        clock.adopt_dut(proc)
        clock.start()
        clock.wait_until(3.0)
        out, err = proc.communicate(timeout=10)
        count, note = clock.escapes()
    finally:
        if proc.poll() is None:
            proc.kill()
        clock.close()
    assert proc.returncode == 0 and out.strip() == "parent done", err
    assert count >= 1
    assert "not the DUT's main process" in note and "real time" in note


def run_python_dut(tmp: Path, code: str, until_s: float,
                   **clock_args: float) -> tuple[str, tuple[int, str]]:
    clock = LockstepClock(tmp / "ls", **clock_args)
    proc = subprocess.Popen([sys.executable, "-c", code], env=clock.child_env(os.environ),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        clock.adopt_dut(proc)
        clock.start()
        clock.wait_until(until_s)
        escapes = clock.escapes()
        # A DUT that has just finished may still be flushing its output as it exits:
        # give it a moment before killing it, or the output is lost (a harness race).
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
        out, _err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        clock.close()
    return out, escapes


def test_two_threads_sleeping_at_once_share_virtual_time(lockstep_built, tmp_path) -> None:
    # A worker sleeps 1 s and the main thread 1.5 s from t = 0: together they take 1.5 s
    # of virtual time, not 2.5. The main thread sleeps longer on purpose: had it woken
    # first, its join() would wait on a lock (a futex, not interposed: README) while the
    # worker still slept, and virtual time could not move -- a race, not a property.
    # (Once ~1 run in 10 hung here: one thread took the wake byte meant for both, the
    # other woke late, and the runner jumped past the main thread's deadline -- first by
    # reading the page twice, then by reading a torn (state, deadline): 200/200 since.)
    code = ("import threading, time\n"
            "t0 = time.monotonic()\n"
            "t = threading.Thread(target=time.sleep, args=(1.0,))\n"
            "t.start()\ntime.sleep(1.5)\nt.join()\n"
            "print(round(time.monotonic() - t0, 6))\n")
    out, (count, note) = run_python_dut(tmp_path, code, 3.0)
    assert out.strip() == "1.5" and count == 0, note


def test_thread_in_an_uninterposed_wait_stops_time_and_is_reported(lockstep_built, tmp_path):
    # A thread blocked on a lock (a futex: not interposed) may be about to do anything, so
    # virtual time must not move on the main thread's sleep alone; the runner gives up.
    code = ("import threading, time\n"
            "time.sleep(0.1)\n"  # single-threaded so far: passes the t = 0 handshake
            "threading.Thread(target=threading.Event().wait, daemon=True).start()\n"
            "time.sleep(1.0)\nprint('slept')\n")
    out, (count, note) = run_python_dut(tmp_path, code, 2.0, escape_timeout_s=1.0)
    assert count >= 1 and "has not blocked in an interposed wait" in note, note
    assert "slept" not in out


def test_page_layout_matches_the_header() -> None:
    header = (REPO_ROOT / "src" / "hilbench" / "lockstep" / "hiltime_page.h").read_text()
    assert f"sizeof(struct ht_page) == {pg.SIZE}" in header
    assert "0x4d544c48u" in header.lower() and pg.MAGIC == 0x4D544C48


def _digest(run_dir: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(run_dir.iterdir()) if p.name in ("bus.jsonl", "can.log")
            or p.suffix == ".tlog"}


def test_three_lockstep_runs_give_identical_recordings(bench_built, lockstep_built, tmp_path):
    digests, verdicts = [], []
    for i in range(3):
        out = tmp_path / f"o{i}"
        proc = subprocess.run([sys.executable, "-m", "hilbench.cli", "run",
                               str(BUILTIN_DIR / "safety" / "front_left.toml"), "--clock",
                               "lockstep", "--out", str(out)], capture_output=True, text=True,
                              timeout=300, cwd=REPO_ROOT)
        assert proc.returncode == 0, proc.stderr
        (run,) = json.loads((out / "results.json").read_text())["runs"]
        assert run["timing"]["clock"] == "lockstep"
        digests.append(_digest(Path(run["run_dir"])))
        verdicts.append([(v["name"], v["passed"], v["detail"]) for v in run["verdicts"]])
    assert len(digests[0]) == 3  # bus.jsonl, can.log and the MAVLink .tlog
    assert digests[0] == digests[1] == digests[2]
    assert verdicts[0] == verdicts[1] == verdicts[2]
    # No wall-clock data: every CAN frame carries the fixed virtual date.
    first = (Path(run["run_dir"]) / "can.log").read_text().splitlines()[0]
    assert first.startswith("(1767225600.000000)")


def test_hub_reports_frames_in_flight_until_they_are_read(lockstep_built) -> None:
    import can

    from hilbench.lockstep.hubquiet import HubQuiet
    from hilbench.vcan.namespace import VcanNamespace

    with VcanNamespace() as ns:
        ns.up("vcan0")
        tx, rx = ns.bus("vcan0"), ns.bus("vcan0")
        quiet = HubQuiet(ns.directory)
        try:
            assert quiet.busy() == 0
            tx.send(can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=False))
            # Queued for rx (and perhaps still for the hub) until rx reads it.
            assert quiet.busy() >= 1
            assert rx.recv(timeout=2.0) is not None
            assert quiet.busy() == 0
        finally:
            quiet.close()
            tx.shutdown()
            rx.shutdown()


def test_settled_ask_routes_first_and_leaves_the_askers_own_queues_to_it(
        lockstep_built, tmp_path: Path) -> None:
    # HV_OP_QUIET_SETTLED: frames queued to the asking process's own sockets are its to
    # drain (not "in flight"); a frame queued to another process's socket is.
    import can

    from hilbench.lockstep.hubquiet import HubQuiet
    from hilbench.vcan.namespace import VcanNamespace

    frame = can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=False)
    with VcanNamespace() as ns:
        ns.up("vcan0")
        tx, rx = ns.bus("vcan0"), ns.bus("vcan0")
        quiet = HubQuiet(ns.directory)
        other = None
        try:
            assert quiet.settled_busy() == 0
            tx.send(frame)
            assert quiet.settled_busy() == 0  # routed, and queued only to our own rx
            assert rx.recv(timeout=2.0) is not None
            # Another process's socket that does not read: its queued frame is in flight.
            ready = tmp_path / "ready"
            other = subprocess.Popen([sys.executable, "-c", (
                "import sys, time, pathlib\n"
                "from hilbench.vcan.pycan import HilVcanBus\n"
                f"bus = HilVcanBus(channel='vcan0', namespace={str(ns.directory)!r})\n"
                f"pathlib.Path({str(ready)!r}).touch()\n"
                "time.sleep(60)\n")], cwd=REPO_ROOT)
            deadline = time.monotonic() + 20
            while not ready.exists():
                assert time.monotonic() < deadline and other.poll() is None
                time.sleep(0.02)
            tx.send(frame)
            assert quiet.settled_busy() >= 1
            assert quiet.busy() >= 1  # the plain ask agrees
            assert rx.recv(timeout=2.0) is not None
        finally:
            if other is not None:
                other.kill()
                other.wait()
            quiet.close()
            tx.shutdown()
            rx.shutdown()


def test_lockstep_bus_delivers_synchronously_in_put_order() -> None:
    import zenoh

    from hilbench.bus import zenoh_config
    from hilbench.lockstep.bus import LockstepBus

    with zenoh.open(zenoh_config()) as session:
        bus = LockstepBus(session, "hil/test-sync", publish=False)
        everything = bus.queue("**")
        latest = bus.latest("plant/state")
        for i in range(500):
            bus.put("plant/state", {"t": i})
            assert latest.get() == {"t": i}  # no thread in between: there at once
            bus.put("plant/cmd", {"t": i})
        got = []
        while not everything.empty():
            got.append(everything.get())
        assert got == [(k, {"t": i}) for i in range(500) for k in ("plant/state", "plant/cmd")]
        bus.close()


DATED_READER = r'''
import fcntl, select, socket, struct, time
s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
s.bind(("vcan0",))
s.setsockopt(socket.SOL_SOCKET, 35, 1)  # SO_TIMESTAMPNS
select.select([s], [], [], 10.0)
data, anc, flags, addr = s.recvmsg(16, 1024)
print("cmsg", *[struct.unpack("qq", d[:16]) for level, kind, d in anc if kind == 35])
print("ioctl", struct.unpack("qq", fcntl.ioctl(s, 0x8907, bytes(16))))  # SIOCGSTAMPNS
print("now", time.time())
'''


def test_received_frames_are_dated_on_virtual_time(lockstep_built) -> None:
    import can

    from hilbench.lockstep.clock import VIRTUAL_EPOCH_S
    from hilbench.vcan.namespace import VcanNamespace

    with VcanNamespace() as ns:
        ns.up("vcan0")
        clock = LockstepClock(ns.directory / "ls")
        clock.attach_hub(ns.directory)
        env = clock.child_env(ns.child_env(dict(os.environ)))
        proc = subprocess.Popen([sys.executable, "-c", DATED_READER], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        bus = ns.bus("vcan0")
        try:
            clock.adopt_dut(proc)
            clock.count_sends(bus)
            clock.start()
            clock.wait_until(1.5)
            bus.send(can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=False))
            clock.settle()
            clock.wait_until(2.0)
            out, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
            bus.shutdown()
            clock.close()
    stamp = f"({VIRTUAL_EPOCH_S + 1}, 500000000)"
    assert out.splitlines() == [f"cmsg {stamp}", f"ioctl {stamp}",
                                f"now {VIRTUAL_EPOCH_S + 1.5}"], err


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_hub_stays_hot_only_while_a_lockstep_runner_is_attached() -> None:
    # The hub spins (yielding) while a quiet-asker is connected, so that lockstep hand-overs
    # skip the vCPU wake-up; a real-time run's hub must never burn a core.
    from hilbench.lockstep.hubquiet import HubQuiet
    from hilbench.vcan.namespace import VcanNamespace

    with VcanNamespace() as ns:
        ns.up("vcan0")
        pid = ns._hub.pid
        cold0 = _cpu_s(pid)
        time.sleep(0.5)
        cold = _cpu_s(pid) - cold0
        quiet = HubQuiet(ns.directory)
        assert quiet.busy() == 0
        hot0 = _cpu_s(pid)
        contended = False
        for _ in range(100):  # asks 3 ms apart: within the hub's 5 ms spin window
            time.sleep(0.003)
            quiet.busy()
            contended |= _contended(probes=5)
        hot = _cpu_s(pid) - hot0
        quiet.close()
        time.sleep(0.05)
        after0 = _cpu_s(pid)
        time.sleep(0.5)
        after = _cpu_s(pid) - after0
    assert cold < 0.05 and after < 0.05, (cold, after)
    # On a contended machine the hub gives way by design (hilbench.lockstep.spin): then it
    # must still spin more than when cold, not a tenth of a core.
    if contended:
        assert hot > cold, (hot, cold)
    else:
        assert hot > 0.1, f"the hub slept between asks ({hot:.3f} s of CPU): hot mode is off"


def _contended(probes: int = 200) -> bool:
    """Whether a yield came back late: the sign the hub's spin policy acts on."""
    from hilbench.lockstep.spin import CONTENDED_YIELD_S

    late = 0
    for _ in range(probes):
        t0 = time.perf_counter()
        os.sched_yield()
        late += time.perf_counter() - t0 >= CONTENDED_YIELD_S
    return late > 0
