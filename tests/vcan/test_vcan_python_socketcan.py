"""python-can's own `socketcan` interface, unmodified, in a child process under the preload."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import can
import pytest

from hilbench.vcan.namespace import VcanNamespace

# Runs in the child: a plain python-can socketcan user that knows nothing of hilvcan.
ECHO_CHILD = r"""
import json, sys, can
bus = can.Bus(interface="socketcan", channel="vcan0", fd=True,
              can_filters=[{"can_id": 0x100, "can_mask": 0x700, "extended": False}])
print("ready", flush=True)
while True:
    msg = bus.recv(10.0)
    if msg is None:
        print(json.dumps({"timeout": True}), flush=True)
        break
    print(json.dumps({"id": msg.arbitration_id, "data": msg.data.hex(), "fd": msg.is_fd,
                      "brs": msg.bitrate_switch, "ts": msg.timestamp,
                      "channel": msg.channel}), flush=True)
    # Echo under an id the child's own filter rejects.
    bus.send(can.Message(arbitration_id=msg.arbitration_id ^ 0x400, data=msg.data,
                         is_extended_id=False, is_fd=msg.is_fd,
                         bitrate_switch=msg.bitrate_switch))
    if msg.arbitration_id == 0x1FF:
        break
bus.shutdown()
"""

OWN_CHILD = r"""
import json, can
tx = can.Bus(interface="socketcan", channel="vcan1", receive_own_messages=True)
rx = can.Bus(interface="socketcan", channel="vcan1")
tx.send(can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, data=b"own"))
own, other = tx.recv(2.0), rx.recv(2.0)
print(json.dumps({"own": own is not None and own.arbitration_id,
                  "own_ext": own is not None and own.is_extended_id,
                  "other": other is not None and other.data.hex()}))
tx.shutdown(); rx.shutdown()
"""


def _child(ns: VcanNamespace, script: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", script], env=ns.child_env(),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def test_socketcan_send_receive_filters_timestamps_fd(namespace: VcanNamespace) -> None:
    child = _child(namespace, ECHO_CHILD)
    assert child.stdout is not None
    line = child.stdout.readline()
    assert line.strip() == "ready", line + child.stderr.read()
    sent_at = time.time()
    with namespace.bus("vcan0", fd=True) as bench_bus:
        bench_bus.send(can.Message(arbitration_id=0x123, data=b"\x01\x02\x03",
                                   is_extended_id=False))
        bench_bus.send(can.Message(arbitration_id=0x234, data=b"\xff", is_extended_id=False))
        bench_bus.send(can.Message(arbitration_id=0x155, data=bytes(range(20)), is_fd=True,
                                   bitrate_switch=True, is_extended_id=False))
        bench_bus.send(can.Message(arbitration_id=0x1FF, data=b"", is_extended_id=False))
        echoes = [bench_bus.recv(5.0) for _ in range(3)]
    out, err = child.communicate(timeout=15)
    assert child.returncode == 0, err
    seen = [json.loads(x) for x in out.splitlines()]
    assert [s.get("id") for s in seen] == [0x123, 0x155, 0x1FF], seen  # 0x234 filtered
    assert seen[0]["data"] == "010203" and not seen[0]["fd"]
    assert seen[1]["fd"] and seen[1]["brs"] and seen[1]["data"] == bytes(range(20)).hex()
    assert all(s["channel"] == "vcan0" for s in seen)
    stamps = [s["ts"] for s in seen]
    assert stamps == sorted(stamps)
    assert sent_at - 0.01 <= stamps[0] <= sent_at + 5.0  # kernel-style wall-clock receive time
    assert [m.arbitration_id for m in echoes if m] == [0x523, 0x555, 0x5FF]
    assert echoes[1].is_fd and echoes[1].bitrate_switch
    assert bytes(echoes[1].data) == bytes(range(20))


def test_socketcan_receive_own_messages(namespace: VcanNamespace) -> None:
    child = _child(namespace, OWN_CHILD)
    out, err = child.communicate(timeout=15)
    assert child.returncode == 0, err
    result = json.loads(out)
    assert result == {"own": 0x1ABCDE, "own_ext": True, "other": b"own".hex()}


def test_socketcan_unknown_channel_fails_cleanly(namespace: VcanNamespace) -> None:
    script = (
        "import can\n"
        "try:\n    can.Bus(interface='socketcan', channel='nosuch0')\n"
        "except OSError as e:\n    print('errno', e.errno)\n"
    )
    child = _child(namespace, script)
    out, err = child.communicate(timeout=15)
    assert "errno 19" in out, out + err  # ENODEV, as the kernel says


@pytest.mark.parametrize("count", [500])
def test_socketcan_burst_is_lossless_and_ordered(namespace: VcanNamespace, count: int) -> None:
    script = (
        "import can\n"
        "bus = can.Bus(interface='socketcan', channel='vcan0')\n"
        f"for i in range({count}):\n"
        "    bus.send(can.Message(arbitration_id=i & 0x7FF, data=i.to_bytes(4, 'little'),"
        " is_extended_id=False))\n"
        "bus.shutdown()\n"
    )
    with namespace.bus("vcan0") as rx:
        child = _child(namespace, script)
        got = []
        while len(got) < count:
            msg = rx.recv(5.0)
            if msg is None:
                break
            got.append(int.from_bytes(msg.data, "little"))
        _, err = child.communicate(timeout=15)
    assert child.returncode == 0, err
    assert got == list(range(count))


THREADED_CHILD = r"""
import json, threading, can
rx = can.Bus(interface="socketcan", channel="vcan0")
tx = can.Bus(interface="socketcan", channel="vcan0")
got = []
done = threading.Event()
class Collect(can.Listener):
    def on_message_received(self, msg):
        got.append(msg.arbitration_id)
        if len(got) == 300:
            done.set()
notifier = can.Notifier(rx, [Collect()])
senders = [threading.Thread(target=lambda base=base: [
    tx.send(can.Message(arbitration_id=base + i, is_extended_id=False)) for i in range(100)])
    for base in (0x100, 0x300, 0x500)]
for t in senders: t.start()
for t in senders: t.join()
done.wait(10)
notifier.stop(); rx.shutdown(); tx.shutdown()
print(json.dumps(sorted(got)))
"""


def test_socketcan_threads_and_notifier(namespace: VcanNamespace) -> None:
    child = _child(namespace, THREADED_CHILD)
    out, err = child.communicate(timeout=30)
    assert child.returncode == 0, err
    want = sorted(base + i for base in (0x100, 0x300, 0x500) for i in range(100))
    assert json.loads(out) == want


PERIODIC_CHILD = r"""
import sys, time, can
bus = can.Bus(interface="socketcan", channel="vcan0")
forever = bus.send_periodic(can.Message(arbitration_id=0x321, data=[1, 2], is_extended_id=False),
                            period=0.01)
counted = bus.send_periodic(can.Message(arbitration_id=0x322, data=[9], is_extended_id=False),
                            period=0.01, duration=0.05)
time.sleep(0.15)
forever.modify_data(can.Message(arbitration_id=0x321, data=[3, 4], is_extended_id=False))
time.sleep(0.1)
forever.stop()
print("stopped", flush=True)
sys.stdin.readline()
bus.shutdown()
"""


def test_socketcan_send_periodic_uses_bcm(namespace: VcanNamespace) -> None:
    """python-can's socketcan send_periodic runs on CAN_BCM (TX_SETUP/TX_DELETE) in the hub."""
    with namespace.bus("vcan0") as rx:
        child = subprocess.Popen([sys.executable, "-c", PERIODIC_CHILD], env=namespace.child_env(),
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
        assert child.stdout is not None and child.stdin is not None
        line = child.stdout.readline()
        assert line.strip() == "stopped", line + child.stderr.read()
        got = []
        while (msg := rx.recv(0.2)) is not None:  # drain what was sent before the stop
            got.append((msg.arbitration_id, bytes(msg.data)))
        after_stop = rx.recv(0.3)
        child.stdin.write("\n")
        child.stdin.flush()
        _, err = child.communicate(timeout=10)
    assert child.returncode == 0, err
    assert got.count((0x322, b"\x09")) == 5  # duration 0.05 s / period 0.01 s: count 5
    assert (0x321, b"\x01\x02") in got and (0x321, b"\x03\x04") in got  # modify_data took
    assert after_stop is None  # stop() deleted the task
