"""Namespaces, the hub's lifecycle, the python-can plugin and `hilbench vcan`."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest
from vcan_helpers import hub_pid, pid_alive, require_tool

from hilbench.vcan import protocol
from hilbench.vcan.namespace import VcanNamespace

REPO = Path(__file__).resolve().parents[2]


def test_namespaces_are_isolated() -> None:
    with VcanNamespace() as one, VcanNamespace() as two:
        one.up("vcan0")
        two.up("vcan0")
        with one.bus("vcan0") as tx, one.bus("vcan0") as rx1, two.bus("vcan0") as rx2:
            tx.send(can.Message(arbitration_id=0x10, is_extended_id=False))
            assert rx1.recv(1.0) is not None
            assert rx2.recv(0.2) is None


def test_stale_socket_from_killed_hub_is_cleaned_up(tmp_path: Path) -> None:
    directory = tmp_path / "ns"
    first = VcanNamespace(directory)
    first.up("vcan0")
    pid = hub_pid(directory)
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    first._hub.wait()  # reap it so the pid is really gone
    assert (directory / protocol.SOCK_NAME).exists()  # the stale socket is left behind
    with VcanNamespace(directory) as second:
        second.up("vcan0")
        assert hub_pid(directory) != pid
        with second.bus("vcan0") as a, second.bus("vcan0") as b:
            a.send(can.Message(arbitration_id=0x1, is_extended_id=False))
            assert b.recv(1.0) is not None
    assert not (directory / protocol.SOCK_NAME).exists()


def test_entry_point_and_any_channel(namespace: VcanNamespace) -> None:
    with can.Bus(interface="hilvcan", channel="any", namespace=str(namespace.directory)) as anyb, \
            namespace.bus("vcan1") as on1:
        on1.send(can.Message(arbitration_id=0x11, is_extended_id=False))
        got = anyb.recv(1.0)
        assert got is not None and got.channel == "vcan1"
        anyb.send(can.Message(arbitration_id=0x12, channel="vcan1", is_extended_id=False))
        back = on1.recv(1.0)
        assert back is not None and back.arbitration_id == 0x12
        with pytest.raises(can.CanOperationError, match=r"msg\.channel"):
            anyb.send(can.Message(arbitration_id=0x13, is_extended_id=False))


def test_plugin_filters_change_after_open(namespace: VcanNamespace) -> None:
    with namespace.bus("vcan0") as tx, namespace.bus("vcan0") as rx:
        rx.set_filters([{"can_id": 0x50, "can_mask": 0x7FF, "extended": False}])
        tx.send(can.Message(arbitration_id=0x51, is_extended_id=False))
        tx.send(can.Message(arbitration_id=0x50, is_extended_id=False))
        got = rx.recv(1.0)
        assert got is not None and got.arbitration_id == 0x50
        assert rx.recv(0.1) is None


def test_plugin_unknown_channel_names_the_fix(namespace: VcanNamespace) -> None:
    with pytest.raises(can.CanInitializationError, match="hilbench vcan up nosuch0"):
        namespace.bus("nosuch0")


def test_plugin_sees_vanished_hub(namespace: VcanNamespace) -> None:
    with namespace.bus("vcan0") as rx:
        pid = hub_pid(namespace.directory)
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        with pytest.raises(can.CanOperationError, match="gone"):
            rx.recv(5.0)


def test_plugin_refuses_fd_on_classic_interface(namespace: VcanNamespace) -> None:
    with namespace.bus("vcan2", fd=True) as bus, pytest.raises(can.CanOperationError, match="MTU"):
        bus.send(can.Message(arbitration_id=0x1, data=bytes(12), is_fd=True, is_extended_id=False))
    with namespace.bus("vcan0") as bus, pytest.raises(can.CanOperationError, match="fd=True"):
        bus.send(can.Message(arbitration_id=0x1, data=bytes(12), is_fd=True, is_extended_id=False))


def test_many_clients(namespace: VcanNamespace) -> None:
    buses = [namespace.bus("vcan0") for _ in range(150)]
    try:
        buses[0].send(can.Message(arbitration_id=0x66, is_extended_id=False))
        assert all(b.recv(2.0) is not None for b in buses[1:])
        assert {i.name: i.clients for i in namespace.interfaces()}["vcan0"] == 150
    finally:
        for b in buses:
            b.shutdown()


def test_plugin_sees_removed_interface(namespace: VcanNamespace) -> None:
    with namespace.bus("vcan1") as rx:
        namespace.down("vcan1")
        with pytest.raises(can.CanOperationError, match="removed"):
            rx.recv(5.0)


def test_fileno_select(namespace: VcanNamespace) -> None:
    import select

    with namespace.bus("vcan0") as tx, namespace.bus("vcan0") as rx:
        assert select.select([rx], [], [], 0.05)[0] == []
        tx.send(can.Message(arbitration_id=0x1, is_extended_id=False))
        assert select.select([rx.fileno()], [], [], 1.0)[0] == [rx.fileno()]


def test_inject_is_a_frame_from_the_wire(namespace: VcanNamespace) -> None:
    with namespace.bus("vcan0") as rx:
        namespace.inject("vcan0", can.Message(arbitration_id=0x7E0, data=b"\x02\x01",
                                              is_extended_id=False))
        got = rx.recv(1.0)
        assert got is not None and got.arbitration_id == 0x7E0 and got.is_rx


def test_bus_load() -> None:
    with VcanNamespace(bitrate=250_000) as ns:
        ns.up("vcan0")
        assert ns.bus_load("vcan0") == 0.0
        with ns.bus("vcan0", receive_own_messages=True) as tx:
            for _ in range(200):
                tx.send(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False))
            for _ in range(200):  # own echoes: the hub has routed every frame
                assert tx.recv(2.0) is not None
        # 200 standard 8-byte frames x 135 bits (worst-case stuffing), all within the
        # last second unless this machine stalled for most of one.
        info = next(i for i in ns.interfaces() if i.name == "vcan0")
        assert (info.frames, info.bits) == (200, 200 * 135)
        assert 0 < ns.bus_load("vcan0") <= 200 * 135 / 250_000 + 1e-9
        # The busiest 100 ms holds at least a tenth of the last second and at most all of it.
        peak = ns.peak_bus_load("vcan0")
        assert ns.bus_load("vcan0") <= peak <= 200 * 135 / 25_000 + 1e-9
        with pytest.raises(KeyError):
            ns.bus_load("vcan9")


def test_bad_names_and_bitrates_are_refused() -> None:
    with VcanNamespace() as ns, pytest.raises(ValueError, match="interface name"):
        ns.up("bad/name")
    with pytest.raises(ValueError, match="bitrate"):
        VcanNamespace(bitrate=0)
    with pytest.raises(ValueError, match="too long"):
        VcanNamespace(Path("/tmp") / ("x" * 120))


def _hilbench(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    assert args[0] == "vcan"
    return subprocess.run([sys.executable, "-m", "hilbench", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=60)


def test_hilbench_registers_vcan() -> None:
    from hilbench.cli import COMMAND_MODULES

    assert "hilbench.commands.vcan" in COMMAND_MODULES


def test_cli_up_status_exec_down(tmp_path: Path) -> None:
    d = str(tmp_path / "ns")
    up = _hilbench("vcan", "up", "--dir", d, "vcan0", "vcan1")
    assert up.returncode == 0, up.stderr
    pid = hub_pid(Path(d))
    assert pid is not None and pid_alive(pid)  # the hub outlives the CLI
    status = _hilbench("vcan", "status", "--dir", d)
    assert "vcan0" in status.stdout and "vcan1" in status.stdout
    # exec brings up what is missing (vcan2), runs the program, then removes vcan2 again.
    ex = _hilbench("vcan", "exec", "--dir", d, "vcan0", "vcan2", "--",
                   require_tool("cansend"), "vcan2", "123#11")
    assert ex.returncode == 0, ex.stderr
    names = [i.name for i in protocol.list_interfaces(Path(d))]
    assert names == ["vcan0", "vcan1"]
    failed = _hilbench("vcan", "exec", "--dir", d, "vcan0", "--", "sh", "-c", "exit 7")
    assert failed.returncode == 7
    assert _hilbench("vcan", "down", "--dir", d, "vcan0", "vcan1").returncode == 0
    assert not pid_alive(pid)
    assert "no hub running" in _hilbench("vcan", "status", "--dir", d).stdout


def test_cli_exec_starts_and_stops_its_own_hub(tmp_path: Path) -> None:
    d = str(tmp_path / "ns")
    ex = _hilbench("vcan", "exec", "--dir", d, "vcan0", "--",
                   require_tool("cangen"), "vcan0", "-n", "5")
    assert ex.returncode == 0, ex.stderr
    assert not protocol.hub_running(Path(d))


def test_cli_bad_input_exits_2(tmp_path: Path) -> None:
    d = str(tmp_path / "ns")
    no_sep = _hilbench("vcan", "exec", "--dir", d, "vcan0", "cansend")
    assert no_sep.returncode == 2 and "--" in no_sep.stderr
    bad = _hilbench("vcan", "up", "--dir", d, "way-too-long-name0")
    assert bad.returncode == 2 and "interface name" in bad.stderr
    missing = _hilbench("vcan", "exec", "--dir", d, "vcan0", "--", "/nonexistent/dut")
    assert missing.returncode == 2 and "command not found" in missing.stderr
    assert not protocol.hub_running(Path(d))


def test_hub_exits_with_its_owner(tmp_path: Path) -> None:
    d = tmp_path / "ns"
    owner = subprocess.run(
        [sys.executable, "-c",
         "import sys; from hilbench.vcan.namespace import VcanNamespace; "
         "VcanNamespace(sys.argv[1]).up('vcan0'); print(open(sys.argv[1] + '/hub.pid').read())",
         str(d)],
        cwd=REPO, capture_output=True, text=True, timeout=30, check=True,
    )
    pid = int(owner.stdout)
    deadline = time.monotonic() + 5
    while pid_alive(pid) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not pid_alive(pid), "an owned hub outlived the process that started it"
