"""Debian can-utils (candump, cansend, cangen), unmodified, under the preload."""

from __future__ import annotations

import subprocess
import time

import can
from vcan_helpers import require_tool

from hilbench.vcan.namespace import VcanNamespace


def _wait_clients(ns: VcanNamespace, name: str, count: int, timeout: float = 5.0) -> None:
    """Wait until `count` sockets are bound on `name` (a started candump is listening)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if {i.name: i.clients for i in ns.interfaces()}.get(name, 0) >= count:
            return
        time.sleep(0.01)
    raise AssertionError(f"{count} clients never bound on {name}")


def _candump(ns: VcanNamespace, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [require_tool("candump"), "-L", *args], env=ns.child_env(),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _frames(out: str) -> list[tuple[str, str]]:
    """(interface, frame) pairs from candump -L lines '(ts) vcan0 123#11'."""
    return [(line.split()[1], line.split()[2]) for line in out.splitlines() if line.strip()]


def test_cansend_to_candump(namespace: VcanNamespace) -> None:
    dump = _candump(namespace, "-n", "4", "vcan0")
    _wait_clients(namespace, "vcan0", 1)
    for frame in ("123#DEADBEEF", "1F334455#1122", "321##1112233", "7FF#R"):
        subprocess.run([require_tool("cansend"), "vcan0", frame], env=namespace.child_env(),
                       check=True, timeout=10)
    out, err = dump.communicate(timeout=10)
    assert dump.returncode == 0, err
    # candump shows the FD flags byte: BRS from cansend plus FDF, as Linux >= 6.2 sets it.
    assert _frames(out) == [("vcan0", "123#DEADBEEF"), ("vcan0", "1F334455#1122"),
                            ("vcan0", "321##5112233"), ("vcan0", "7FF#R")]


def test_candump_filters(namespace: VcanNamespace) -> None:
    only = _candump(namespace, "-n", "1", "vcan0,123:7FF")
    inverted = _candump(namespace, "-n", "1", "vcan0,123~7FF")
    # 0~0 is an inverted empty mask, which matches nothing: only error frames pass.
    errors = _candump(namespace, "-n", "1", "vcan0,0~0,#FFFFFFFF")
    _wait_clients(namespace, "vcan0", 3)
    for frame in ("123#01", "456#02", "20000040#0000000000000000"):  # last: bus-off error frame
        subprocess.run([require_tool("cansend"), "vcan0", frame], env=namespace.child_env(),
                       check=True, timeout=10)
    assert _frames(only.communicate(timeout=10)[0]) == [("vcan0", "123#01")]
    assert _frames(inverted.communicate(timeout=10)[0]) == [("vcan0", "456#02")]
    assert _frames(errors.communicate(timeout=10)[0]) == [("vcan0", "20000040#0000000000000000")]


def test_cangen_to_plugin(namespace: VcanNamespace) -> None:
    with namespace.bus("vcan0") as rx:
        gen = subprocess.run(
            [require_tool("cangen"), "vcan0", "-n", "200", "-g", "0", "-I", "2A5", "-L", "8",
             "-D", "i"],
            env=namespace.child_env(), capture_output=True, text=True, timeout=30,
        )
        assert gen.returncode == 0, gen.stderr
        got = []
        while len(got) < 200:
            msg = rx.recv(3.0)
            if msg is None:
                break
            got.append(msg)
    assert len(got) == 200
    assert {m.arbitration_id for m in got} == {0x2A5}
    # -D i: the first payload byte counts up frame by frame.
    assert [m.data[0] for m in got] == [i & 0xFF for i in range(200)]


def test_cangen_fd_to_plugin(namespace: VcanNamespace) -> None:
    with namespace.bus("vcan0", fd=True) as rx:
        gen = subprocess.run(
            [require_tool("cangen"), "vcan0", "-f", "-b", "-n", "20", "-g", "0", "-L", "32"],
            env=namespace.child_env(), capture_output=True, text=True, timeout=30,
        )
        assert gen.returncode == 0, gen.stderr
        got = [rx.recv(3.0) for _ in range(20)]
    assert all(m is not None and m.is_fd and m.bitrate_switch and len(m.data) == 32 for m in got)


def test_plugin_to_candump_any(namespace: VcanNamespace) -> None:
    dump = _candump(namespace, "-n", "3", "any")
    _wait_clients(namespace, "vcan1", 1)
    with namespace.bus("vcan0") as b0, namespace.bus("vcan1") as b1:
        b0.send(can.Message(arbitration_id=0x10, data=b"\x01", is_extended_id=False))
        b1.send(can.Message(arbitration_id=0x11, data=b"\x02", is_extended_id=False))
        b0.send(can.Message(arbitration_id=0x12345, data=b"\x03", is_extended_id=True))
        out, err = dump.communicate(timeout=10)
    assert dump.returncode == 0, err
    # Order is kept per sending socket; across sockets the hub may interleave differently.
    frames = _frames(out)
    assert [f for f in frames if f[0] == "vcan0"] == [("vcan0", "010#01"), ("vcan0", "00012345#03")]
    assert [f for f in frames if f[0] == "vcan1"] == [("vcan1", "011#02")]


def test_cangen_to_candump_on_two_interfaces(namespace: VcanNamespace) -> None:
    dump = _candump(namespace, "-n", "20", "vcan0", "vcan1")
    _wait_clients(namespace, "vcan1", 1)
    for name in ("vcan0", "vcan1"):
        subprocess.run([require_tool("cangen"), name, "-n", "10", "-g", "1", "-I", "100"],
                       env=namespace.child_env(), check=True, timeout=30)
    out, err = dump.communicate(timeout=10)
    assert dump.returncode == 0, err
    frames = _frames(out)
    assert [f for f in frames if f[0] == "vcan0"] and [f for f in frames if f[0] == "vcan1"]
    assert len(frames) == 20 and all(f[1].startswith("100#") for f in frames)
