"""`hilbench perf vcan`: SocketCAN latency and throughput, next to the bus limit, on the
userspace hub and -- where the kernel has CAN -- on kernel vcan, in one call.

Two unmodified SocketCAN programs (src/hilbench/vcan/perf.c) run on each
backend's interfaces (under the preload, or in a private network namespace):

* latency: ping-pong between two processes; each answer carries its send
  time (CLOCK_MONOTONIC), so the receiver measures one-way latency directly;
* throughput: one process floods, another counts what arrives (frames/s and
  frames lost), then the same at a paced 20x the bus limit, which must be
  lossless;
* the bench side's python-can round trip (the plugin, or python-can's socketcan).

The bus limit is 500 kbit/s / 125 bits per 8-byte frame, about 4000 frames/s
(0.25 ms a frame). Figures only; nothing here asserts on timing. On an
emulated CPU (a QEMU guest without KVM) the figures are the emulator's and
say so.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time
from typing import Any

import can

from hilbench.emulation import emulated_cpu
from hilbench.errors import BadInput
from hilbench.vcan import hubproc
from hilbench.vcan.backend import CanSetup, kernel_vcan_available, open_can

PERF_BINARY = hubproc.BUILD_DIR / "hilvcan-perf"
BITRATE = 500_000
BITS_PER_FRAME = 125  # 8-byte standard frame with typical stuffing: 0.25 ms at 500 kbit/s
BUS_LIMIT = BITRATE / BITS_PER_FRAME
TARGET_LATENCY_US = 50.0
TARGET_FACTOR = 20


def _fields(text: str) -> dict[str, float]:
    out = {}
    for line in text.splitlines():
        key, _, value = line.partition(" ")
        if value:
            out[key] = float(value)
    return out


def _run_probe(setup: CanSetup, *args: str, timeout: float = 300) -> dict[str, float]:
    result = setup.run([str(PERF_BINARY), *args], capture_output=True, text=True,
                       timeout=timeout, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"hilvcan-perf {' '.join(args)} failed: {result.stderr.strip()}")
    return _fields(result.stdout)


def _start_ready(setup: CanSetup, *args: str) -> subprocess.Popen:
    proc = setup.popen([str(PERF_BINARY), *args], stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    if proc.stdout.readline().strip() != "ready":
        proc.kill()
        raise RuntimeError(f"hilvcan-perf {args[0]} did not start: {proc.stderr.read()}")
    return proc


def _drops(setup: CanSetup) -> float | None:
    """Slow-reader drops the hub counted on vcan0 (the kernel counts them per socket only)."""
    if setup.namespace is None:
        return None
    return float(next(i.drops for i in setup.namespace.interfaces() if i.name == "vcan0"))


def measure_latency(setup: CanSetup, samples: int) -> dict[str, float]:
    """One-way process-to-process latency over `samples` ping-pongs."""
    pong = _start_ready(setup, "pong", "vcan0")
    try:
        return _run_probe(setup, "ping", "vcan0", str(samples))
    finally:
        pong.wait(timeout=30)


def measure_throughput(setup: CanSetup, frames: int, rate: float = 0.0) -> dict[str, Any]:
    """Frames/s from one process to another; rate 0 floods, else paces the sender."""
    drops_before = _drops(setup)
    sink = _start_ready(setup, "sink", "vcan0", str(frames))
    sent = _run_probe(setup, "source", "vcan0", str(frames), str(rate))
    out, err = sink.communicate(timeout=120)
    if sink.returncode != 0:
        raise RuntimeError(f"hilvcan-perf sink failed: {err.strip()}")
    got = _fields(out)
    after = _drops(setup)
    drops = None if after is None or drops_before is None else after - drops_before
    return {"sent_rate": sent["rate"], "rate": got["rate"], "received": got["received"],
            "sent": float(frames), "drops": drops}


def measure_bus_rtt(setup: CanSetup, samples: int) -> list[float]:
    """Round trips in microseconds between two of the bench's python-can buses."""
    rtts = []
    with setup.bus("vcan1") as a, setup.bus("vcan1") as b:
        msg = can.Message(arbitration_id=0x10, data=bytes(8), is_extended_id=False)
        for _ in range(samples):
            t0 = time.perf_counter()
            a.send(msg)
            got = b.recv(2.0)
            b.send(msg)
            back = a.recv(2.0)
            if got is None or back is None:
                raise RuntimeError("python-can round trip lost a frame")
            rtts.append((time.perf_counter() - t0) * 1e6)
    return rtts


def _title(setup: CanSetup) -> str:
    if setup.kind == "kernel":
        return "kernel vcan (a private network namespace), C SocketCAN probes"
    return "userspace SocketCAN (hilvcan hub + LD_PRELOAD), C SocketCAN probes"


def _measure(setup: CanSetup, seconds: float, emulated: str | None) -> None:
    samples = max(2000, int(10000 * seconds))
    flood_frames = max(50_000, int(150_000 * seconds))
    paced_rate = TARGET_FACTOR * BUS_LIMIT
    lat = measure_latency(setup, samples)
    flood = measure_throughput(setup, flood_frames)
    paced = measure_throughput(setup, int(paced_rate * seconds), rate=paced_rate)
    rtt = sorted(measure_bus_rtt(setup, max(500, samples // 10)))
    p99 = rtt[int(len(rtt) * 0.99) - 1]
    print(_title(setup) + (f"  [emulated guest: {emulated}; these are the emulator's figures]"
                           if emulated else ""))
    print(f"  latency one-way   median {lat['oneway_median_us']:7.1f} us   "
          f"p99 {lat['oneway_p99_us']:7.1f} us   (round trip median {lat['rtt_median_us']:.1f} us,"
          f" {int(lat['samples'])} samples; target median <= {TARGET_LATENCY_US:.0f} us)")
    print(f"  bus limit         {BUS_LIMIT:9.0f} frames/s  (8-byte frames at "
          f"{BITRATE // 1000} kbit/s, {1e3 / BUS_LIMIT:.2f} ms each)")
    drops = "" if flood["drops"] is None else f" (slow-reader drops {flood['drops']:.0f})"
    print(f"  flood throughput  {flood['rate']:9.0f} frames/s  = {flood['rate'] / BUS_LIMIT:5.1f}x "
          f"bus limit; sender {flood['sent_rate']:.0f}/s, lost "
          f"{flood['sent'] - flood['received']:.0f} of {flood['sent']:.0f}{drops} "
          f"(target >= {TARGET_FACTOR}x)")
    lost = paced["sent"] - paced["received"]
    print(f"  paced at {TARGET_FACTOR}x       {paced['rate']:9.0f} frames/s  received "
          f"{paced['received']:.0f} of {paced['sent']:.0f}, lost {lost:.0f}")
    which = "socketcan" if setup.kind == "kernel" else "hilvcan plugin"
    print(f"  python-can ({which}) round trip median {statistics.median(rtt):.1f} us, "
          f"p99 {p99:.1f} us ({len(rtt)} samples, two buses in one process)")


def main(args: argparse.Namespace) -> int:
    """Measure each backend there is and print; returns 0 (figures, not a pass/fail)."""
    seconds = getattr(args, "seconds", None) or 2.0
    hubproc.ensure_built()
    emulated = emulated_cpu()
    backends = ["userspace", *(["kernel"] if kernel_vcan_available() else [])]
    for backend in backends:
        try:
            setup = open_can(backend, ("vcan0", "vcan1"))
        except BadInput as exc:  # a kernel with CAN, but no namespace of our own here
            print(f"kernel vcan: not measured: {exc}")
            continue
        with setup:
            _measure(setup, seconds, emulated)
    if len(backends) == 1:
        print("kernel vcan: not measured: this kernel has no CAN (the guest kernel of the "
              "tests has: `make test-guest` runs `hilbench perf vcan` there)")
    return 0
