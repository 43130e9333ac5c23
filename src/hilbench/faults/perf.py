"""Figures for the fault injector and the serial proxy (prints; asserts nothing).

    python -m hilbench.faults.perf

* the cost of each hook per call with a fault active (what a node pays per step);
* the latency the serial proxy adds: a scan written into a pty standing in for the
  board until the DUT's pty can read all of it.
"""

from __future__ import annotations

import os
import select
import tempfile
import time
import timeit
import tty
from collections.abc import Callable
from pathlib import Path

from hilbench.faults.base import Channels
from hilbench.faults.injector import make_channels
from hilbench.protocol.can_codec import WheelchairCan
from hilbench.protocol.ultrasonic import UltrasonicEncoder


def _us(call: Callable[[], object], number: int) -> float:
    return min(timeit.repeat(call, number=number, repeat=5)) / number * 1e6


def hook_costs() -> list[tuple[str, float]]:
    """(label, microseconds per call) for representative faults."""
    scan = UltrasonicEncoder().scan(0, [1.0] * 12)
    fid, data = WheelchairCan().encode("JOYSTICK_DEMAND", {"v_d": 0.5, "w_d": 0.0}, 1)
    out = []

    def ch(kind: str, target: str) -> Channels:
        return make_channels([{"kind": kind, "target": target}], seed=0)

    none = Channels()
    out.append(("can_tx, no fault", _us(lambda: none.can_tx("joystick", "JOYSTICK_DEMAND",
                                                             fid, data, 1.0), 20000)))
    for kind in ("can_drop", "can_bad_crc", "can_frozen_counter"):
        c = ch(kind, "joystick")
        out.append((f"can_tx, {kind}", _us(lambda c=c: c.can_tx(
            "joystick", "JOYSTICK_DEMAND", fid, data, 1.0), 20000)))
    for kind in ("sonar_noise", "sonar_ghost", "sonar_delay"):
        c = ch(kind, "all")
        out.append((f"ultrasonic_readings (12 sensors), {kind}", _us(
            lambda c=c: c.ultrasonic_readings(1.0, [1.0] * 12, [100] * 12), 5000)))
    c = ch("sonar_off", "sensor0")
    out.append((f"ultrasonic_bytes ({len(scan)} B scan), sonar_off",
                _us(lambda: c.ultrasonic_bytes(1.0, scan), 2000)))
    for kind in ("sonar_bitflip", "sonar_truncate", "sonar_baud"):
        c = ch(kind, "stream")
        out.append((f"ultrasonic_bytes ({len(scan)} B scan), {kind}",
                    _us(lambda c=c: c.ultrasonic_bytes(1.0, scan), 200)))
    return out


def proxy_latency(scans: int = 300) -> list[float]:
    """Milliseconds from writing a scan into the board's pty to reading all of it on the
    DUT's pty, through a running SerialProxyNode."""
    import zenoh

    from hilbench.bus import RunBus, zenoh_config
    from hilbench.clock import RealTimeClock
    from hilbench.nodes.base import RunContext
    from hilbench.nodes.serial_proxy import SerialProxyNode
    from hilbench.scenario import BUILTIN_DIR, load_scenario

    board, board_slave = os.openpty()
    tty.setraw(board_slave)
    dut_master, dut_slave = os.openpty()
    tty.setraw(dut_master)
    tty.setraw(dut_slave)
    os.set_blocking(dut_master, False)
    lat: list[float] = []
    try:
        with zenoh.open(zenoh_config()) as session:
            bus = RunBus(session, "hil/proxy-perf")
            ctx = RunContext(bus=bus, run_dir=Path(tempfile.mkdtemp()), seed=0,
                             scenario=load_scenario(BUILTIN_DIR / "safety" / "ahead.toml"),
                             pty_master=dut_master, clock=RealTimeClock())
            node = SerialProxyNode(os.ttyname(board_slave))
            node.start(ctx)
            enc = UltrasonicEncoder()
            for k in range(scans):
                frame = enc.scan(k, [1.0] * 12)
                t0 = time.perf_counter()
                os.write(board, frame)
                got = 0
                while got < len(frame):
                    select.select([dut_slave], [], [], 1.0)
                    got += len(os.read(dut_slave, 65536))
                lat.append((time.perf_counter() - t0) * 1e3)
                time.sleep(0.01)
            node.stop()
            bus.close()
    finally:
        for fd in (board, board_slave, dut_master, dut_slave):
            os.close(fd)
    return sorted(lat)


def main() -> int:
    """Print the figures."""
    print("fault hook cost per call (best of 5):")
    for label, us in hook_costs():
        print(f"  {label:48s} {us:9.1f} us")
    lat = proxy_latency()
    print(f"serial proxy, board pty -> DUT pty, one 612-byte scan (n={len(lat)}): "
          f"p50 {lat[len(lat) // 2]:.3f} ms, p99 {lat[int(len(lat) * 0.99)]:.3f} ms, "
          f"max {lat[-1]:.3f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
