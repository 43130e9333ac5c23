"""`hilbench perf vcan`: userspace SocketCAN latency and throughput, next to the bus limit.

Two unmodified SocketCAN programs (src/hilbench/vcan/perf.c) run under the preload
in a private namespace:

* latency: ping-pong between two processes; each answer carries its send
  time (CLOCK_MONOTONIC), so the receiver measures one-way latency directly;
* throughput: one process floods, another counts what arrives (frames/s and
  frames lost), then the same at a paced 20x the bus limit, which must be
  lossless;
* the python-can plugin's own round trip, as the bench side sees it.

The bus limit is 500 kbit/s / 125 bits per 8-byte frame, about 4000 frames/s
(0.25 ms a frame). Figures only; nothing here asserts on timing.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time

import can

from hilbench.vcan import hubproc
from hilbench.vcan.namespace import VcanNamespace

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


def _run_probe(ns: VcanNamespace, *args: str, timeout: float = 120) -> dict[str, float]:
    result = subprocess.run([str(PERF_BINARY), *args], env=ns.child_env(),
                            capture_output=True, text=True, timeout=timeout, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"hilvcan-perf {' '.join(args)} failed: {result.stderr.strip()}")
    return _fields(result.stdout)


def _start_ready(ns: VcanNamespace, *args: str) -> subprocess.Popen:
    proc = subprocess.Popen([str(PERF_BINARY), *args], env=ns.child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    if proc.stdout.readline().strip() != "ready":
        proc.kill()
        raise RuntimeError(f"hilvcan-perf {args[0]} did not start: {proc.stderr.read()}")
    return proc


def measure_latency(ns: VcanNamespace, samples: int) -> dict[str, float]:
    """One-way process-to-process latency over `samples` ping-pongs."""
    pong = _start_ready(ns, "pong", "vcan0")
    try:
        return _run_probe(ns, "ping", "vcan0", str(samples))
    finally:
        pong.wait(timeout=10)


def measure_throughput(ns: VcanNamespace, frames: int, rate: float = 0.0) -> dict[str, float]:
    """Frames/s from one process to another; rate 0 floods, else paces the sender."""
    drops_before = next(i.drops for i in ns.interfaces() if i.name == "vcan0")
    sink = _start_ready(ns, "sink", "vcan0", str(frames))
    sent = _run_probe(ns, "source", "vcan0", str(frames), str(rate))
    out, err = sink.communicate(timeout=60)
    if sink.returncode != 0:
        raise RuntimeError(f"hilvcan-perf sink failed: {err.strip()}")
    got = _fields(out)
    drops = next(i.drops for i in ns.interfaces() if i.name == "vcan0") - drops_before
    return {"sent_rate": sent["rate"], "rate": got["rate"], "received": got["received"],
            "sent": float(frames), "drops": float(drops)}


def measure_plugin_rtt(ns: VcanNamespace, samples: int) -> list[float]:
    """Round trips in microseconds between two python-can plugin buses in this process."""
    rtts = []
    with ns.bus("vcan1") as a, ns.bus("vcan1") as b:
        msg = can.Message(arbitration_id=0x10, data=bytes(8), is_extended_id=False)
        for _ in range(samples):
            t0 = time.perf_counter()
            a.send(msg)
            got = b.recv(2.0)
            b.send(msg)
            back = a.recv(2.0)
            if got is None or back is None:
                raise RuntimeError("python-can plugin round trip lost a frame")
            rtts.append((time.perf_counter() - t0) * 1e6)
    return rtts


def main(args: argparse.Namespace) -> int:
    """Measure and print; returns 0 (figures, not a pass/fail)."""
    seconds = getattr(args, "seconds", None) or 2.0
    hubproc.ensure_built()
    samples = max(2000, int(10000 * seconds))
    flood_frames = max(50_000, int(150_000 * seconds))
    paced_rate = TARGET_FACTOR * BUS_LIMIT
    with VcanNamespace(bitrate=BITRATE) as ns:
        ns.up("vcan0", "vcan1")
        lat = measure_latency(ns, samples)
        flood = measure_throughput(ns, flood_frames)
        paced = measure_throughput(ns, int(paced_rate * seconds), rate=paced_rate)
        plugin = sorted(measure_plugin_rtt(ns, max(500, samples // 10)))
    p99 = plugin[int(len(plugin) * 0.99) - 1]
    print("userspace SocketCAN (hilvcan hub + LD_PRELOAD), C SocketCAN probes")
    print(f"  latency one-way   median {lat['oneway_median_us']:7.1f} us   "
          f"p99 {lat['oneway_p99_us']:7.1f} us   (round trip median {lat['rtt_median_us']:.1f} us,"
          f" {int(lat['samples'])} samples; target median <= {TARGET_LATENCY_US:.0f} us)")
    print(f"  bus limit         {BUS_LIMIT:9.0f} frames/s  (8-byte frames at "
          f"{BITRATE // 1000} kbit/s, {1e3 / BUS_LIMIT:.2f} ms each)")
    print(f"  flood throughput  {flood['rate']:9.0f} frames/s  = {flood['rate'] / BUS_LIMIT:5.1f}x "
          f"bus limit; sender {flood['sent_rate']:.0f}/s, lost "
          f"{flood['sent'] - flood['received']:.0f} of {flood['sent']:.0f} (slow-reader drops "
          f"{flood['drops']:.0f}) (target >= {TARGET_FACTOR}x)")
    lost = paced["sent"] - paced["received"]
    print(f"  paced at {TARGET_FACTOR}x       {paced['rate']:9.0f} frames/s  received "
          f"{paced['received']:.0f} of {paced['sent']:.0f}, lost {lost:.0f}")
    print(f"  python-can plugin round trip median {statistics.median(plugin):.1f} us, "
          f"p99 {p99:.1f} us ({len(plugin)} samples, two buses in one process)")
    return 0
