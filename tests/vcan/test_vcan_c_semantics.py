"""CAN_RAW semantics from a C program under the preload (tests/vcan/can_semantics.c)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import can
import pytest
from vcan_helpers import hub_pid

from hilbench.vcan.namespace import VcanNamespace

CASES = [
    "loopback",
    "own_msgs",
    "loopback_off",
    "filters",
    "join_filters",
    "error_frames",
    "fd_frames",
    "poll_epoll_select",
    "nonblocking",
    "interfaces",
    "enodev",
    "timestamps",
    "unbound_and_rebind",
    "batch_calls",
    "drop_count",
    "before_bind",
    "bcm_tx",
]


@pytest.mark.parametrize("case", CASES)
def test_c_case(case: str, namespace: VcanNamespace, semantics_binary: Path) -> None:
    result = subprocess.run(
        [str(semantics_binary), case, "vcan0", "vcan1", "vcan2"],
        env=namespace.child_env(), capture_output=True, text=True, timeout=30,
    )
    assert result.returncode == 0, result.stderr + result.stdout


def _start_bound(binary: Path, case: str, ns: VcanNamespace) -> subprocess.Popen:
    proc = subprocess.Popen(
        [str(binary), case, "vcan0", "vcan1", "vcan2"], env=ns.child_env(),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "bound"
    return proc


def test_interface_removed_gives_enodev(namespace: VcanNamespace, semantics_binary: Path) -> None:
    proc = _start_bound(semantics_binary, "wait_gone", namespace)
    namespace.down("vcan0")
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, out + err
    assert "No such device" in out


def test_vanished_hub_gives_error_not_hang(
    namespace: VcanNamespace, semantics_binary: Path
) -> None:
    proc = _start_bound(semantics_binary, "wait_gone", namespace)
    pid = hub_pid(namespace.directory)
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, out + err


def test_crashed_client_does_not_disturb_others(
    namespace: VcanNamespace, semantics_binary: Path
) -> None:
    with namespace.bus("vcan0") as rx, namespace.bus("vcan0") as tx:
        crashers = [_start_bound(semantics_binary, "hang", namespace) for _ in range(3)]
        for proc in crashers:
            proc.kill()
            proc.wait()
        time.sleep(0.05)
        for i in range(50):
            tx.send(can.Message(arbitration_id=0x200 + i, data=[i], is_extended_id=False))
        got = [rx.recv(2.0) for _ in range(50)]
        assert [m.arbitration_id for m in got if m is not None] == [0x200 + i for i in range(50)]
        clients = {i.name: i.clients for i in namespace.interfaces()}
        assert clients["vcan0"] == 2, "the crashed clients were not cleaned up"


def _survives(namespace: VcanNamespace, semantics_binary: Path, case: str,
              disrupt: Callable[[subprocess.Popen[str]], None], frame_id: int) -> None:
    """Run the C case `case` until it has bound, `disrupt` the namespace under it, then let
    it send: its frame must arrive on vcan0 with `frame_id`."""
    proc = subprocess.Popen(
        [str(semantics_binary), case, "vcan0", "vcan1", "vcan2"],
        env=namespace.child_env(), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
    )
    assert proc.stdout is not None and proc.stdin is not None
    assert proc.stdout.readline().strip() == "bound"
    disrupt(proc)
    with namespace.bus("vcan0") as rx:
        proc.stdin.write("go\n")
        proc.stdin.flush()
        got = rx.recv(5.0)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, out + err
    assert got is not None and got.arbitration_id == frame_id


def test_socket_survives_hub_restart(namespace: VcanNamespace, semantics_binary: Path) -> None:
    def restart_hub(proc: subprocess.Popen[str]) -> None:
        pid = hub_pid(namespace.directory)
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        namespace._hub.wait()
        namespace.up("vcan0")  # a fresh hub in the same namespace

    _survives(namespace, semantics_binary, "rebind_after_restart", restart_hub, 0x55)


def test_interface_removed_then_recreated(namespace: VcanNamespace, semantics_binary: Path) -> None:
    def recreate(proc: subprocess.Popen[str]) -> None:
        namespace.down("vcan0")
        assert proc.stdout.readline().strip() == "unbound", proc.stderr.read()
        namespace.up("vcan0")

    _survives(namespace, semantics_binary, "iface_recreated", recreate, 0x56)


def test_socket_inherited_across_execve(namespace: VcanNamespace, semantics_binary: Path) -> None:
    proc = subprocess.Popen(
        [str(semantics_binary), "inherit", "vcan0", "vcan1", "vcan2"],
        env=namespace.child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.strip() == "ready", line + proc.stderr.read()
    with namespace.bus("vcan0") as bus:
        bus.send(can.Message(arbitration_id=0x456, is_extended_id=False))  # filtered away
        bus.send(can.Message(arbitration_id=0x123, is_extended_id=False))
        got = bus.recv(5.0)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, out + err
    assert got is not None and got.arbitration_id == 0x124
