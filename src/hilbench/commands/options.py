"""Options that several commands share, defined once."""

from __future__ import annotations

import argparse

CAN_BACKENDS = ("auto", "kernel", "userspace")
CLOCKS = ("realtime", "lockstep")


def add_controller(parser: argparse.ArgumentParser, *, default: str | None = None) -> None:
    """`--controller CMD|external`: the DUT command template (default: the reference)."""
    from hilbench.nodes.dut import REFERENCE_DUT

    parser.add_argument("--controller", default=REFERENCE_DUT if default is None else default,
                        metavar="CMD|external",
                        help="DUT command template with {can}, {ultrasonic}, {baud}; "
                             "'external' starts nothing (default: the reference controller"
                             + (", or the campaign file's [run] controller" if default == ""
                                else "") + ")")


def add_can_backend(parser: argparse.ArgumentParser) -> None:
    """`--can-backend auto|kernel|userspace`."""
    parser.add_argument("--can-backend", choices=CAN_BACKENDS, default="auto",
                        help="kernel vcan, the bench's userspace vcan, or auto (kernel where "
                             "it can be used; default)")


def add_clock(parser: argparse.ArgumentParser) -> None:
    """`--clock realtime|lockstep`."""
    parser.add_argument("--clock", choices=CLOCKS, default="realtime",
                        help="realtime (paced to the wall clock) or lockstep (the DUT on "
                             "virtual time: the same verdicts, bit-identical recordings)")
