"""One back-to-back suite over both CAN backends (kernel vcan and the userspace hub).

The kernel cases are `kernel_can`: where this kernel has no CAN they run in
the guest kernel (tests/guest_plugin.py). Each setup is a world of its own --
a hub, or a network namespace on the kernel -- so the plain names vcan0 and
vcan1 clash with nothing, not even a vcan0 of the machine's.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import can
import pytest
from vcan_helpers import require_tool

from hilbench.vcan.backend import CanSetup, kernel_vcan_available, open_can


@pytest.fixture(params=[pytest.param("kernel", marks=pytest.mark.kernel_can), "userspace"])
def setup(request: pytest.FixtureRequest) -> Iterator[CanSetup]:
    with open_can(request.param, ("vcan0", "vcan1")) as opened:
        assert opened.kind == request.param
        yield opened


@pytest.fixture(params=[pytest.param("kernel", marks=pytest.mark.kernel_can), "userspace",
                        "in-process"])
def bench_setup(request: pytest.FixtureRequest) -> Iterator[CanSetup]:
    """As `setup`, and the hub in this process too (a lockstep runner's): for the cases
    where only this process's buses talk (nobody else would turn that hub)."""
    kind = "userspace" if request.param == "in-process" else request.param
    with open_can(kind, ("vcan0", "vcan1"),
                  in_process_hub=request.param == "in-process") as opened:
        assert opened.kind == kind
        yield opened


def _names(setup: CanSetup) -> tuple[str, str]:
    return setup.names[0], setup.names[1]


def test_back_to_back_classic(bench_setup: CanSetup) -> None:
    setup = bench_setup
    a_name, _ = _names(setup)
    with setup.bus(a_name) as a, setup.bus(a_name) as b:
        a.send(can.Message(arbitration_id=0x101, data=bytes(range(8)), is_extended_id=False))
        a.send(can.Message(arbitration_id=0x1234567, data=b"\x01", is_extended_id=True))
        first, second = b.recv(2.0), b.recv(2.0)
        assert first is not None and second is not None
        assert (first.arbitration_id, bytes(first.data)) == (0x101, bytes(range(8)))
        assert second.is_extended_id and second.arbitration_id == 0x1234567
        assert a.recv(0.1) is None  # no own messages unless asked


def test_own_messages(bench_setup: CanSetup) -> None:
    setup = bench_setup
    a_name, _ = _names(setup)
    with setup.bus(a_name, receive_own_messages=True) as a:
        a.send(can.Message(arbitration_id=0x222, data=b"me", is_extended_id=False))
        own = a.recv(2.0)
        assert own is not None and own.arbitration_id == 0x222 and not own.is_rx


def test_filters(bench_setup: CanSetup) -> None:
    setup = bench_setup
    a_name, _ = _names(setup)
    with setup.bus(a_name) as tx, setup.bus(
        a_name, can_filters=[{"can_id": 0x300, "can_mask": 0x7F0, "extended": False}]
    ) as rx:
        for can_id in (0x305, 0x405, 0x30F):
            tx.send(can.Message(arbitration_id=can_id, is_extended_id=False))
        got = [rx.recv(1.0) for _ in range(2)]
        assert [m.arbitration_id for m in got if m] == [0x305, 0x30F]
        assert rx.recv(0.1) is None


def test_fd(bench_setup: CanSetup) -> None:
    setup = bench_setup
    a_name, _ = _names(setup)
    with setup.bus(a_name, fd=True) as tx, setup.bus(a_name, fd=True) as rx:
        tx.send(can.Message(arbitration_id=0x7AB, data=bytes(range(64)), is_fd=True,
                            bitrate_switch=True, is_extended_id=False))
        got = rx.recv(2.0)
        assert got is not None and got.is_fd and got.bitrate_switch
        assert bytes(got.data) == bytes(range(64))


def test_interfaces_are_separate(bench_setup: CanSetup) -> None:
    setup = bench_setup
    a_name, b_name = _names(setup)
    with setup.bus(a_name) as a, setup.bus(b_name) as b:
        a.send(can.Message(arbitration_id=0x1, is_extended_id=False))
        assert b.recv(0.2) is None


def test_unmodified_binary_via_child_env(setup: CanSetup) -> None:
    a_name, _ = _names(setup)
    with setup.bus(a_name) as rx:
        setup.run([require_tool("cansend"), a_name, "5A5#C0FFEE"], check=True, timeout=10)
        got = rx.recv(2.0)
        assert got is not None and got.arbitration_id == 0x5A5
        assert bytes(got.data) == b"\xc0\xff\xee"


def test_candump_filters_what_cansend_sends(setup: CanSetup) -> None:
    # can-utils as shipped: candump keeps only 0x123; cansend sends 0x456 (dropped by the
    # filter) and 0x123 until candump has its two (it may start listening late).
    dump = setup.popen([require_tool("candump"), "-L", "-n", "2", "vcan0,123:7FF"],
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while dump.poll() is None and time.monotonic() < deadline:
        for frame in ("456#02", "123#01"):
            setup.run([require_tool("cansend"), "vcan0", frame], check=True, timeout=10)
        time.sleep(0.05)
    out, err = dump.communicate(timeout=10)
    assert dump.returncode == 0, err
    assert [line.split()[1:] for line in out.splitlines()] == [["vcan0", "123#01"]] * 2


def test_cangen_to_the_bench_in_order(setup: CanSetup) -> None:
    with setup.bus("vcan0") as rx:
        setup.run([require_tool("cangen"), "vcan0", "-n", "50", "-g", "1", "-I", "321",
                   "-L", "4", "-D", "i"], check=True, timeout=60)
        got = [rx.recv(2.0) for _ in range(50)]
    assert all(m is not None and m.arbitration_id == 0x321 for m in got)
    # -D i: the first data byte counts up, so order and completeness show.
    assert [m.data[0] for m in got if m is not None] == list(range(50))


def test_python_can_send_periodic(bench_setup: CanSetup) -> None:
    setup = bench_setup
    # On the kernel python-can opens a CAN_BCM socket for this when it is called: it must
    # open in the run's world too.
    with setup.bus("vcan0") as tx, setup.bus("vcan0") as rx:
        task = tx.send_periodic(can.Message(arbitration_id=0x55, data=b"\x07",
                                            is_extended_id=False), 0.02, duration=0.3)
        got = []
        while (m := rx.recv(1.0)) is not None:
            got.append(m)
        task.stop()
    assert 8 <= len(got) <= 16 and all(m.arbitration_id == 0x55 for m in got), len(got)


@pytest.mark.parametrize("case", ["loopback", "own_msgs", "filters", "join_filters",
                                  "error_frames", "poll_epoll_select", "nonblocking",
                                  "unbound_and_rebind", "batch_calls", "drop_count",
                                  "before_bind", "bcm_tx"])
def test_c_semantics(setup: CanSetup, semantics_binary: Path, case: str) -> None:
    a_name, b_name = _names(setup)
    result = setup.run([str(semantics_binary), case, a_name, b_name], capture_output=True,
                       text=True, timeout=30)
    assert result.returncode == 0, result.stderr


def test_auto_says_which_it_took(tmp_path: Path) -> None:
    with open_can("auto", ("vcan0",), directory=tmp_path / "ns") as chosen:
        assert chosen.kind in ("kernel", "userspace")
        if not kernel_vcan_available():
            assert chosen.kind == "userspace"
            assert "kernel has no CAN support" in chosen.reason
    if chosen.kind == "userspace":
        assert not (tmp_path / "ns" / "hub.pid").exists()


def test_bad_backend_name() -> None:
    with pytest.raises(ValueError, match="--can-backend must be one of"):
        open_can("virtual")
