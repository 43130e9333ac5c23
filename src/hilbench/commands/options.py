"""Options that several commands share, defined once."""

from __future__ import annotations

import argparse
from typing import Any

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


def add_live(parser: argparse.ArgumentParser) -> None:
    """`--live [PORT]` and `--pace X`: watch the run in Foxglove as it goes."""
    from hilbench.live.server import DEFAULT_PORT

    parser.add_argument("--live", nargs="?", const=DEFAULT_PORT, default=None, type=_port,
                        metavar="PORT",
                        help=f"serve the run live to Foxglove over WebSocket (default port "
                             f"{DEFAULT_PORT}, 0 for any free one; on loopback unless "
                             "--zenoh-listen opens the run to other hosts)")
    parser.add_argument("--pace", type=_pace, default=None, metavar="X",
                        help="lockstep: hold virtual time to at most X times the wall clock "
                             "(1 = real time), so a person can watch; recordings unchanged")


def check_pace(pace: float | None, clock: str) -> None:
    """BadInput for `--pace` without `--clock lockstep`."""
    if pace is not None and clock != "lockstep":
        from hilbench.errors import BadInput

        raise BadInput(f"--pace {pace:g}: only with --clock lockstep (a real-time run is paced "
                       "to the wall clock already)")


def open_live(port: int | None, zenoh_listen: list[str] | tuple[str, ...] = ()) -> Any:
    """The live server `--live PORT` asks for (None without --live); prints where it is."""
    if port is None:
        return None
    import sys

    from hilbench.live.server import LiveServer, live_host
    from hilbench.resources import LIVE_LAYOUT_PATH

    server = LiveServer(port=port, host=live_host(zenoh_listen))
    print(f"live: Foxglove WebSocket on {server.url} (Foxglove: Open connection -> "
          f"Foxglove WebSocket; layout {LIVE_LAYOUT_PATH})", file=sys.stderr, flush=True)
    return server


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"--live {text!r}: give a TCP port 0-65535 "
                                         "(0: any free port)")
    return port


def _pace(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = 0.0
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"--pace {text!r}: give a factor > 0 (1 = real time, "
                                         "10 = ten times faster)")
    return x
