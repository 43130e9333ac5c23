"""`hilbench vcan up|down|status|exec`: userspace CAN interfaces from the command line."""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from pathlib import Path

from hilbench.errors import BadInput
from hilbench.vcan import protocol


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Add the `vcan` subcommand and its actions to the hilbench parser."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--dir",
        type=Path,
        default=None,
        help=f"namespace directory (default ${protocol.DIR_ENV} or /tmp/hilvcan-$UID/default)",
    )
    p = subparsers.add_parser("vcan", help="userspace SocketCAN interfaces (no kernel vcan needed)")
    actions = p.add_subparsers(dest="vcan_action", required=True)

    up = actions.add_parser("up", parents=[common], help="create interfaces, starting the hub")
    up.add_argument("names", nargs="+", metavar="NAME")
    up.add_argument("--bitrate", type=int, default=protocol.DEFAULT_BITRATE,
                    help="bit rate for the bus-load figure (default 500000)")
    up.add_argument("--classic", action="store_true",
                    help="MTU 16 (no CAN FD), like a kernel vcan without `mtu 72`")
    up.set_defaults(func=_up)

    down = actions.add_parser("down", parents=[common],
                              help="remove interfaces; the hub stops with the last one")
    down.add_argument("names", nargs="+", metavar="NAME")
    down.set_defaults(func=_down)

    status = actions.add_parser("status", parents=[common], help="interfaces, clients, bus load")
    status.set_defaults(func=_status)

    ex = actions.add_parser(
        "exec", parents=[common],
        help="run a program on the interfaces: exec NAME... -- CMD ARGS",
    )
    ex.add_argument("rest", nargs=argparse.REMAINDER, metavar="NAME... -- CMD ARGS")
    ex.set_defaults(func=_exec)


def _directory(args: argparse.Namespace) -> Path:
    return Path(args.dir) if args.dir is not None else protocol.default_directory()


def _bad_input(message: str) -> Exception:
    return BadInput(message)


def _check_names(names: list[str]) -> None:
    for name in names:
        try:
            protocol.check_ifname(name)
        except ValueError as exc:
            raise _bad_input(f"vcan: {exc}") from exc


def _up(args: argparse.Namespace) -> int:
    from hilbench.vcan.namespace import VcanNamespace

    _check_names(args.names)
    if not 0 < args.bitrate <= 20_000_000:
        raise _bad_input(f"vcan up: --bitrate must be 1..20000000 bit/s, got {args.bitrate}")
    ns = VcanNamespace(_directory(args), bitrate=args.bitrate, detach=True)
    ns.up(*args.names, fd=not args.classic)  # the hub keeps running after we exit
    for info in ns.interfaces():
        if info.name in args.names:
            print(f"{info.name}: up (ifindex {info.ifindex}, mtu {info.mtu}) in {ns.directory}")
    return 0


def _down(args: argparse.Namespace) -> int:
    from hilbench.vcan import hubproc
    from hilbench.vcan.namespace import VcanNamespace

    _check_names(args.names)
    directory = _directory(args)
    ns = VcanNamespace(directory)
    ns.down(*args.names)
    if protocol.hub_running(directory) and not ns.interfaces():
        hubproc.stop_hub(directory)
    return 0


def _status(args: argparse.Namespace) -> int:
    directory = _directory(args)
    if not protocol.hub_running(directory):
        print(f"no hub running in {directory}")
        return 0
    infos = protocol.list_interfaces(directory)
    print(f"hub in {directory}")
    print(f"{'name':<16}{'ifindex':>11}{'mtu':>5}{'bitrate':>9}{'clients':>8}"
          f"{'frames':>10}{'drops':>7}{'load':>8}{'peak':>8}")
    for i in infos:
        print(f"{i.name:<16}{i.ifindex:>11}{i.mtu:>5}{i.bitrate:>9}{i.clients:>8}"
              f"{i.frames:>10}{i.drops:>7}{i.load:>8.1%}{i.peak_load:>8.1%}")
    return 0


def _exec(args: argparse.Namespace) -> int:
    from hilbench.vcan.namespace import VcanNamespace

    rest = list(args.rest)
    if "--" not in rest:
        raise _bad_input("vcan exec: expected NAME... -- CMD ARGS (no `--` before the command)")
    split = rest.index("--")
    names, command = rest[:split], rest[split + 1:]
    if not names:
        raise _bad_input("vcan exec: name at least one interface before `--`, e.g. vcan0")
    if not command:
        raise _bad_input("vcan exec: nothing to run after `--`")
    _check_names(names)
    directory = _directory(args)
    hub_was_running = protocol.hub_running(directory)
    existing = {i.name for i in protocol.list_interfaces(directory)} if hub_was_running else set()
    ns = VcanNamespace(directory)
    ns.up(*names)
    try:
        try:
            proc = subprocess.Popen(command, env=ns.child_env())
        except (FileNotFoundError, PermissionError) as exc:
            raise _bad_input(
                f"vcan exec: command not found: {command[0]} ({exc.strerror})"
            ) from exc
        try:
            status = proc.wait()
        except KeyboardInterrupt:
            proc.send_signal(signal.SIGINT)
            status = proc.wait()
    finally:
        # Leave the namespace as we found it.
        ns.down(*[n for n in names if n not in existing])
        if not hub_was_running:
            ns.shutdown()
    if status < 0:
        print(f"hilbench vcan exec: {command[0]} killed by signal {-status}", file=sys.stderr)
        return 128 - status
    return status
