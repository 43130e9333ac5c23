"""Kernel CAN: every run a network namespace of its own; without privileges, what is left.

All `kernel_can`: where this kernel has no CAN they run in the guest kernel,
as root there. "Without privileges" is root with every capability dropped
(`setpriv --bounding-set=-all`), which is what a container gives: no
CAP_NET_ADMIN or CAP_SYS_ADMIN, so no interfaces and no namespaces of one's
own -- but still able to read the checkout and its Python.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import can
import pytest
from support import HILBENCH, REPO_ROOT

from hilbench.vcan.backend import open_can

pytestmark = pytest.mark.kernel_can

NO_CAPABILITIES = ["setpriv", "--bounding-set=-all", "--inh-caps=-all", "--no-new-privs"]


def _frame(can_id: int) -> can.Message:
    return can.Message(arbitration_id=can_id, data=b"\x01", is_extended_id=False)


def _machine_interfaces() -> set[str]:
    return set(os.listdir("/sys/class/net"))


@pytest.fixture
def machine_vcan() -> Iterator[str]:
    """A kernel vcan in the machine's own network namespace, as a user would make one."""
    name = f"hvx{os.getpid() % 10000}"
    for args in (["add", name, "type", "vcan"], ["set", name, "up"]):
        subprocess.run(["ip", "link", *args], check=True)
    try:
        yield name
    finally:
        subprocess.run(["ip", "link", "del", name], check=False)


def test_two_runs_on_vcan0_are_worlds_apart() -> None:
    before = _machine_interfaces()
    one = open_can("kernel", ("vcan0",))
    with open_can("kernel", ("vcan0",)) as two:
        assert one.isolated and two.isolated and one.kind == two.kind == "kernel"
        with one.bus("vcan0") as tx1, one.bus("vcan0") as rx1, two.bus("vcan0") as rx2:
            tx1.send(_frame(0x101))
            got = rx1.recv(2.0)
            assert got is not None and got.arbitration_id == 0x101
            assert rx2.recv(0.5) is None, "run two heard run one's frame"
        # A program started in a run sees the name it was given, in its own world.
        shown = two.run(["ip", "-br", "link", "show", "vcan0"], capture_output=True, text=True)
        assert shown.returncode == 0 and shown.stdout.startswith("vcan0"), shown
        assert _machine_interfaces() == before, "a run's vcan showed up in the machine's namespace"
        # The first to finish takes nothing of the other's with it.
        one.shutdown()
        with two.bus("vcan0", receive_own_messages=True) as b:
            b.send(_frame(0x202))
            got = b.recv(2.0)
            assert got is not None and got.arbitration_id == 0x202
    assert _machine_interfaces() == before


def test_named_existing_interfaces_are_shared_and_said_so(
        machine_vcan: str, caplog: pytest.LogCaptureFixture) -> None:
    with open_can("kernel", (machine_vcan,), existing=True) as setup:
        assert setup.kind == "kernel" and not setup.isolated
        assert "not isolated" in setup.reason
        assert "up to you" in caplog.text
        with setup.bus(machine_vcan) as tx, can.Bus(interface="socketcan",
                                                    channel=machine_vcan) as outside:
            tx.send(_frame(0x303))
            got = outside.recv(2.0)
            assert got is not None and got.arbitration_id == 0x303
    assert machine_vcan in _machine_interfaces(), "the user's interface was removed"


def _without_capabilities(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*NO_CAPABILITIES, sys.executable, "-c", code], capture_output=True,
                          text=True, timeout=300, cwd=REPO_ROOT)


def test_without_privileges_auto_falls_back_to_the_hub_and_says_why() -> None:
    proc = _without_capabilities(
        "import json; from hilbench.vcan.backend import open_can\n"
        "with open_can('auto', ('vcan0',)) as s: print(json.dumps([s.kind, s.reason]))")
    assert proc.returncode == 0, proc.stderr
    kind, reason = json.loads(proc.stdout)
    assert kind == "userspace"
    assert "no private network namespace" in reason and "CAP_SYS_ADMIN" in reason


def test_without_privileges_kernel_uses_named_existing_interfaces(machine_vcan: str) -> None:
    code = ("import json, can; from hilbench.vcan.backend import open_can\n"
            f"with open_can('kernel', ({machine_vcan!r},), existing=True) as s:\n"
            f"    b = s.bus({machine_vcan!r}); b.send(can.Message(arbitration_id=0x404,"
            " is_extended_id=False)); b.shutdown()\n"
            "    print(json.dumps([s.kind, s.isolated]))")
    with can.Bus(interface="socketcan", channel=machine_vcan) as outside:
        proc = _without_capabilities(code)
        assert proc.returncode == 0, proc.stderr
        got = outside.recv(2.0)
    assert json.loads(proc.stdout) == ["kernel", False]
    assert got is not None and got.arbitration_id == 0x404
    assert "keeping runs apart is then up to you" in proc.stderr


def test_without_privileges_kernel_backend_is_one_line_exit_2(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir(mode=0o777)
    proc = subprocess.run([*NO_CAPABILITIES, *HILBENCH, "run", "safety", "--can-backend",
                           "kernel", "--out", str(out)], capture_output=True, text=True,
                          timeout=300, cwd=REPO_ROOT)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("hilbench: --can-backend kernel: no private network namespace")
    assert "--can-backend userspace" in last and "Traceback" not in proc.stderr
