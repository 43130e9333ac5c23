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
                             "'external' starts nothing (default: the reference controller)")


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


def add_dut_limits(parser: argparse.ArgumentParser) -> None:
    """`--dut-limit NAME=VALUE` (repeatable): the DUT's resource limits."""
    from hilbench.containment.limits import DEFAULT_LIMITS, NAMES

    defaults = ", ".join(f"{n}={'none' if (v := getattr(DEFAULT_LIMITS, n)) is None else v}"
                         for n in NAMES)
    parser.add_argument("--dut-limit", action="append", default=[], metavar="NAME=VALUE",
                        help=f"a resource limit of the DUT and everything it starts, an "
                             f"integer or 'none' (defaults: {defaults}); a DUT that reaches "
                             "one gets a failing dut_limits verdict")


def dut_limits(args: argparse.Namespace):
    """The DutLimits of `--dut-limit` options, or BadInput naming the option."""
    from hilbench.containment.limits import LimitError, limits_from_args
    from hilbench.errors import BadInput

    try:
        return limits_from_args(list(args.dut_limit))
    except LimitError as exc:
        raise BadInput(f"--dut-limit: {exc}") from None
