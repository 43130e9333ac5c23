"""Options that several commands share, defined once.

The `add_*` functions run whenever the parser is built (every `hilbench` start, `--help`
too), so they import only light modules; what checks or opens things imports its own.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

CAN_BACKENDS = ("auto", "kernel", "userspace")
CLOCKS = ("realtime", "lockstep")


def add_controller(parser: argparse.ArgumentParser, *, default: str | None = None) -> None:
    """`--controller CMD|external`: the DUT command template (default: the reference)."""
    from hilbench.nodes import REFERENCE_DUT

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
    from hilbench.live import DEFAULT_PORT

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


# ---- checks of values the parser cannot check by type; each raises BadInput naming the option

#: Baud rates a serial line can be asked for (the DUT template's {baud}).
MAX_BAUD = 4_000_000
#: A run id becomes the Zenoh key prefix hil/<id> and part of file names.
RUN_ID_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.")
MAX_RUN_ID = 100


def check_seed(value: int | None, option: str = "--seed") -> None:
    from hilbench.errors import BadInput
    from hilbench.scenario import MAX_SEED

    if value is not None and not 0 <= value <= MAX_SEED:
        raise BadInput(f"{option} {value}: give an integer from 0 to {MAX_SEED}")


def check_baud(value: int, option: str = "--baud") -> None:
    from hilbench.errors import BadInput

    if not 1 <= value <= MAX_BAUD:
        raise BadInput(f"{option} {value}: give a baud rate from 1 to {MAX_BAUD} "
                       "(the ultrasonic contract uses 230400)")


def check_run_id(value: str | None, option: str = "--run-id") -> None:
    from hilbench.errors import BadInput

    if value is None:
        return
    if not value or len(value) > MAX_RUN_ID or not set(value) <= RUN_ID_CHARS or value[0] == ".":
        raise BadInput(f"{option} {value[:60]!r}: use 1-{MAX_RUN_ID} letters, digits, '-', '_' "
                       "or '.' (not first): it becomes the Zenoh key prefix hil/<id>")


def check_can_name(value: str | None, option: str = "--can") -> None:
    from hilbench.errors import BadInput
    from hilbench.vcan.protocol import check_ifname

    if value is None:
        return
    try:
        check_ifname(value)
    except ValueError as exc:
        raise BadInput(f"{option}: {exc}") from None


def check_endpoints(values: list[str], option: str) -> None:
    """Zenoh endpoints as `PROTO/ADDRESS` (tcp/127.0.0.1:7447)."""
    from hilbench.errors import BadInput

    for value in values:
        proto, sep, address = value.partition("/")
        if not sep or not proto.isalnum() or not address.strip() or any(
                c.isspace() for c in value):
            raise BadInput(f"{option} {value!r}: give a Zenoh endpoint PROTO/ADDRESS, "
                           "e.g. tcp/127.0.0.1:7447")


def check_out_dir(path, option: str = "--out") -> None:
    """Create `path` (a folder) now and check that files can be written in it."""
    import tempfile

    from hilbench.errors import BadInput

    try:
        if path.exists() and not path.is_dir():
            raise BadInput(f"{option} {path}: exists and is not a folder; give a folder")
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except (OSError, ValueError) as exc:
        why = getattr(exc, "strerror", None) or str(exc)
        raise BadInput(f"{option} {path}: cannot write there ({why}); give a writable "
                       "folder") from None


def check_output_file(path, option: str) -> None:
    """A file to write at the end: its folder must exist (or be creatable) and be writable."""
    from hilbench.errors import BadInput

    try:
        if path.is_dir():
            raise BadInput(f"{option} {path}: is a folder; give a file name")
        if len(os.fsencode(path.name)) > 255:
            raise BadInput(f"{option} {path}: the file name is too long; give a shorter one")
    except (OSError, ValueError) as exc:
        raise BadInput(f"{option} {path}: cannot write there ({exc})") from None
    check_out_dir(path.parent if str(path.parent) else type(path)("."), option)


def check_path(path, option: str) -> None:
    """A path that may not exist yet but must be a usable name (length, NUL, permissions)."""
    from hilbench.errors import BadInput

    try:
        path.stat()
    except FileNotFoundError:
        pass
    except (OSError, ValueError) as exc:
        raise BadInput(f"{option} {path}: cannot be used "
                       f"({getattr(exc, 'strerror', None) or exc})") from None


def load_scenarios(paths: list[str]) -> list[Any]:
    """The scenarios of PATH arguments (files, folders, built-in names); none, or a bad
    file, is bad input naming it."""
    from hilbench.errors import BadInput
    from hilbench.scenario import ScenarioError, discover, load_scenario

    try:
        scenarios = [load_scenario(p) for p in discover(paths)]
    except ScenarioError as exc:
        raise BadInput(str(exc)) from None
    if not scenarios:
        raise BadInput(f"{' '.join(paths)}: no scenario files (*.toml) found")
    return scenarios
