"""`hilbench perf TARGET`: benchmarks that print figures (never timed assertions)."""

from __future__ import annotations

import argparse
import importlib

# target -> "module:function"; each function takes the parsed args and returns an exit code.
TARGETS: dict[str, str] = {
    "fmu": "hilbench.perf.fmu:main",
    "loop": "hilbench.perf.loop:main",
    "drivers": "hilbench.drivers.perf:main",
    "world": "hilbench.perf.world:main",
    "vcan": "hilbench.perf.vcan:main",
    "campaign": "hilbench.perf.campaign:main",
    "campaign-hosts": "hilbench.perf.campaign_hosts:main",
    "lockstep": "hilbench.perf.lockstep:main",
    "simavr": "hilbench.perf.simavr:main",
    "remote": "hilbench.perf.remote:main",
    "soak": "hilbench.perf.soak:main",
    "compare": "hilbench.perf.compare:main",
    "live": "hilbench.perf.live:main",
    "startup": "hilbench.perf.startup:main",
}


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("perf", help="run a benchmark and print its figures")
    p.add_argument("target", choices=sorted(TARGETS), help="what to measure")
    p.add_argument("--seconds", type=float, default=None, help="how long to measure")
    p.add_argument("--minutes", type=float, default=None,
                   help="soak: how long to run the scenario set back to back (default 1)")
    p.add_argument("--repeat", type=_positive_int, default=1, metavar="N",
                   help="lockstep, live: run each scenario N times and report the fastest run "
                        "and the median (this VM's speed varies by a third between runs)")
    p.set_defaults(func=_run)


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"--repeat {text!r}: give a whole number >= 1")
    return n


def _run(args: argparse.Namespace) -> int:
    module, func = TARGETS[args.target].split(":")
    return int(importlib.import_module(module).__dict__[func](args) or 0)
