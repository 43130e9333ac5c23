"""The hub inside the calling process (hilbench.vcan.inproc), as lockstep runs use it: the
same CAN_RAW semantics as the hub process, replies while the caller waits, the quiet count,
and a clean reopen."""

from __future__ import annotations

import ctypes
import select
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import can
import pytest
from test_vcan_c_semantics import CASES

from hilbench.vcan import protocol
from hilbench.vcan.hubproc import VcanError
from hilbench.vcan.inproc import InProcessHub
from hilbench.vcan.namespace import VcanNamespace


@pytest.fixture
def local() -> Iterator[VcanNamespace]:
    """vcan0, vcan1 (CAN FD) and vcan2 (classic) on a hub this test process turns."""
    ns = VcanNamespace(in_process=True)
    ns.up("vcan0", "vcan1")
    ns.up("vcan2", fd=False)
    try:
        yield ns
    finally:
        ns.shutdown()
    assert not ns.directory.exists()


def _turn_until_exit(hub: InProcessHub, proc: subprocess.Popen, timeout: float) -> None:
    """Turn the hub (as a lockstep clock does while it waits) until `proc` exits."""
    deadline = time.monotonic() + timeout
    while proc.poll() is None:
        assert time.monotonic() < deadline, "the client never finished: the hub was not turned?"
        select.select([hub], [], [], 0.01)
        hub.pump()


@pytest.mark.parametrize("case", CASES)
def test_c_case_on_the_hub_in_this_process(case: str, local: VcanNamespace,
                                           semantics_binary: Path) -> None:
    # The C suite the hub process passes (test_vcan_c_semantics.py), from another process,
    # under the preload, with this process turning the hub.
    proc = subprocess.Popen([str(semantics_binary), case, "vcan0", "vcan1", "vcan2"],
                            env=local.child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _turn_until_exit(local.local_hub, proc, 30)
    out, err = proc.communicate()
    assert proc.returncode == 0, err + out


def test_no_hub_process_and_replies_come_while_waiting(local: VcanNamespace) -> None:
    # Nothing listens but this process: the bind, the list and the filters below each wait
    # for a reply that only comes because recv_reply turns the local hub.
    assert not (local.directory / "hub.log").exists()  # no hub process was started
    with local.bus("vcan0") as tx, local.bus("vcan0") as rx:
        rx.set_filters([{"can_id": 0x50, "can_mask": 0x7FF, "extended": False}])
        assert {i.name for i in local.interfaces()} == {"vcan0", "vcan1", "vcan2"}
        # This process's own sends are routed by a call, before send() returns.
        assert tx.routes_in_process
        tx.send(can.Message(arbitration_id=0x51, is_extended_id=False))
        tx.send(can.Message(arbitration_id=0x50, is_extended_id=False))
        got = rx.recv(0.05)
        assert got is not None and got.arbitration_id == 0x50
        assert rx.recv(0.05) is None
        # Another process's frame waits in its socket until this process turns the hub.
        child = subprocess.Popen([sys.executable, "-c", CHILD_SENDER, str(local.directory)],
                                 stdout=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 30
            while not select.select([child.stdout], [], [], 0.01)[0]:
                assert time.monotonic() < deadline, "the child never bound"
                local.local_hub.pump()  # its bind waits for the hub's reply
            assert child.stdout.readline().strip() == "sent"
            time.sleep(0.05)
            assert rx.recv(0.05) is None  # not routed: nobody turned the hub
            local.local_hub.pump()
            got = rx.recv(1.0)
            assert got is not None and got.arbitration_id == 0x50 and got.data == b"\x01"
        finally:
            child.kill()
            child.wait()


CHILD_SENDER = """
import sys, time, can
bus = can.Bus(interface="hilvcan", channel="vcan0", namespace=sys.argv[1])
bus.send(can.Message(arbitration_id=0x50, is_extended_id=False, data=b"\\x01"))
print("sent", flush=True)
time.sleep(60)  # the socket stays open until the test kills this process
"""


CHILD_READER = """
import sys, time, can
bus = can.Bus(interface="hilvcan", channel="vcan0", namespace=sys.argv[1])
print("bound", flush=True)
sys.stdin.readline()  # frames stay queued to this socket until told to read
while bus.recv(0.2) is not None:
    pass
print("read", flush=True)
sys.stdin.readline()
"""


def test_settled_busy_counts_frames_another_process_has_not_read(local: VcanNamespace) -> None:
    hub = local.local_hub
    child = subprocess.Popen([sys.executable, "-c", CHILD_READER, str(local.directory)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdin is not None and child.stdout is not None
        while not select.select([child.stdout], [], [], 0.01)[0]:
            hub.pump()  # its bind waits for the hub's reply
        assert child.stdout.readline().strip() == "bound"
        with local.bus("vcan0") as tx, local.bus("vcan0") as own:
            assert hub.settled_busy() == 0
            tx.send(can.Message(arbitration_id=0x123, is_extended_id=False))
            # Queued to the child's socket: in flight. Queued to `own`: ours to drain.
            assert hub.settled_busy() == 1
            child.stdin.write("\n")
            child.stdin.flush()
            assert child.stdout.readline().strip() == "read"
            assert hub.settled_busy() == 0
            assert own.recv(0) is not None
    finally:
        child.kill()
        child.wait()


def test_one_hub_per_process_and_a_clean_reopen(tmp_path: Path) -> None:
    directory = tmp_path / "ns"
    first = VcanNamespace(directory, in_process=True)
    first.up("vcan0")
    with pytest.raises(VcanError, match="already runs in this process"):
        InProcessHub(tmp_path / "other")
    first.shutdown()
    first.shutdown()  # idempotent
    assert not (directory / protocol.SOCK_NAME).exists()
    assert not protocol.LOCAL_HUBS
    with VcanNamespace(directory, in_process=True) as again:
        again.up("vcan0")
        with again.bus("vcan0") as a, again.bus("vcan0") as b:
            a.send(can.Message(arbitration_id=0x7, is_extended_id=False))
            again.local_hub.pump()
            got = b.recv(1.0)
            assert got is not None and got.arbitration_id == 0x7


def test_a_failed_open_releases_the_directory(tmp_path: Path) -> None:
    directory = tmp_path / "ns"
    directory.mkdir()
    (directory / "hub.pid").mkdir()  # the hub cannot write its pid file: the open fails
    with pytest.raises(VcanError, match="did not open"):
        InProcessHub(directory)
    assert not (directory / protocol.SOCK_NAME).exists()
    (directory / "hub.pid").rmdir()
    hub = InProcessHub(directory)  # neither the lock nor the hub's state was left behind
    try:
        assert (directory / protocol.SOCK_NAME).exists()
    finally:
        hub.close()


def test_a_kept_bus_takes_its_frames_by_a_call_in_order(local: VcanNamespace) -> None:
    # What lockstep drains use: the hub keeps the bus's frames instead of writing them to
    # its socket. Frames already in the socket come first; filters still apply.
    with local.bus("vcan0") as tx, local.bus(
            "vcan0", can_filters=[{"can_id": 0x100, "can_mask": 0x700, "extended": False}]
    ) as rx:
        for can_id in (0x101, 0x202, 0x103):
            tx.send(can.Message(arbitration_id=can_id, is_extended_id=False, data=b"s"))
        assert rx.keep_received()
        for can_id in (0x104, 0x205):
            tx.send(can.Message(arbitration_id=can_id, is_extended_id=False, data=b"k"))
        assert rx.recv(0.05) is None  # nothing goes to the socket any more
        assert local.local_hub.kept() == 1  # 0x205 did not pass the filter
        got = rx.take_received(10)
        assert local.local_hub.kept() == 0
        assert [(m.arbitration_id, bytes(m.data)) for m in got] == [
            (0x101, b"s"), (0x103, b"s"), (0x104, b"k")]
        assert all(m.is_rx and m.channel == "vcan0" for m in got)
        assert rx.take_received(10) == []
        for can_id in range(0x110, 0x118):
            tx.send(can.Message(arbitration_id=can_id, is_extended_id=False))
        first, rest = rx.take_received(3), rx.take_received(10)  # the rest waits its turn
        assert [m.arbitration_id for m in first + rest] == list(range(0x110, 0x118))
        local.shutdown()
        with pytest.raises(can.CanOperationError, match="gone"):
            rx.take_received(10)


def test_a_partly_taken_queue_keeps_its_order_as_it_grows(local: VcanNamespace) -> None:
    # A take that finds more than fits leaves the rest; frames kept after it go behind the
    # rest, also when the queue moves what is left to its front to make room.
    lib, take_buf = local.local_hub._lib, ctypes.create_string_buffer(64)
    with local.bus("vcan0") as tx, local.bus("vcan0") as rx:
        assert rx.keep_received()
        sent = 0

        def send(n: int) -> None:
            nonlocal sent
            for _ in range(n):
                tx.send(can.Message(arbitration_id=sent & 0x7FF, is_extended_id=False,
                                    data=sent.to_bytes(4, "little")))
                sent += 1

        got: list[int] = []
        for _ in range(40):  # each round leaves one more frame behind than it takes
            send(3)
            n = lib.hv_inproc_take(rx._token, take_buf, len(take_buf))  # one frame fits
            assert n > 0
            got.append(int.from_bytes(take_buf.raw[4 + 8:4 + 12], "little"))
        assert local.local_hub.kept() == 3 * 40 - 40
        got += [int.from_bytes(bytes(m.data), "little") for m in rx.take_received(1000)]
        assert got == list(range(sent))
        assert local.local_hub.kept() == 0


def test_a_bus_of_another_namespace_is_not_kept(tmp_path: Path, local: VcanNamespace) -> None:
    other = VcanNamespace(tmp_path / "other")  # a hub process: nothing to keep frames in
    other.up("vcan0")
    try:
        with other.bus("vcan0") as bus:
            assert not bus.routes_in_process and not bus.keep_received()
    finally:
        other.shutdown()
