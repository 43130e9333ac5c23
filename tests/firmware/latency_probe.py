"""Prints the reference DUT's CAN round-trip latency on the userspace vcan.

Not a test (it asserts nothing): run ``python tests/firmware/latency_probe.py``
from the repository root after ``make -C firmware_stub``. It starts the real
binary with the integration test's rig (ring stream on a pty, odometry),
then sends JOYSTICK_DEMAND frames one at a time and times each until the
MOTOR_COMMAND answering it arrives.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import can

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import test_firmware_integration as rig_module

from hilbench.vcan.namespace import VcanNamespace

SAMPLES = 500


def main() -> None:
    """Runs the probe and prints median, p95 and max latency."""
    with VcanNamespace() as ns:
        ns.up(rig_module.IFACE)
        rig = rig_module.Rig(ns, rig_module.ASSIST, [])
        rig.world.v_d = 100
        rig.wait_running()
        rig.world.joystick_on = False  # the probe is the joystick now
        tx = ns.bus(rig_module.IFACE)
        latencies_ms: list[float] = []
        for k in range(SAMPLES):
            v = 200 + (k % 300)
            payload = rig_module.velocity_frame("JOYSTICK_DEMAND", v, 0, k % 256)
            sent = time.monotonic()
            tx.send(can.Message(arbitration_id=0x101, data=payload, is_extended_id=False))
            deadline = sent + 0.05
            while time.monotonic() < deadline:
                hits = [c for c in list(rig.commands[-3:]) if c.v == v and c.t >= sent]
                if hits:
                    latencies_ms.append((hits[0].t - sent) * 1000)
                    break
                time.sleep(0.0002)
            time.sleep(0.01)
        tx.shutdown()
        rig.stop()
    latencies_ms.sort()
    p95 = latencies_ms[int(0.95 * (len(latencies_ms) - 1))]
    print(f"JOYSTICK_DEMAND -> MOTOR_COMMAND round trip: {len(latencies_ms)}/{SAMPLES} answered, "
          f"median {statistics.median(latencies_ms):.2f} ms, p95 {p95:.2f} ms, "
          f"max {latencies_ms[-1]:.2f} ms")


if __name__ == "__main__":
    main()
