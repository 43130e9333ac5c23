"""`hilbench board PATH...`: be the ultrasonic board at the far end of a USB serial adapter.

For a run that reads its board with `--ultrasonic serial:DEV` where DEV is QEMU's emulated
USB serial adapter (src/hilbench/board/README.md): joins that run's Zenoh bus, ray-casts
the scenario's world from the run's chair pose and writes the stream into the adapter,
pulling the cable for the scenario's `sonar_unplug` faults.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from hilbench.commands import options
from hilbench.errors import BadInput

if TYPE_CHECKING:
    import zenoh

DEFAULT_OUT = Path("out/board")
#: One attempt to reach the run: short, so that a stop signal is taken between attempts
#: (zenoh.open does not return to Python while it tries).
ATTEMPT_S = 2.0
#: After its last run the board keeps its cable in until that run's runner has closed its
#: session (its serial proxy has let go of the port), at most this long.
LINGER_S = 15.0


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("board", help="feed a USB serial adapter as the ultrasonic "
                                            "board of a run heard over Zenoh")
    p.add_argument("paths", nargs="+", metavar="PATH",
                   help="the scenario files or folders the run was given")
    p.add_argument("--run-id", required=True,
                   help="the run's id, as given to `hilbench run --run-id`")
    p.add_argument("--connect", action="append", required=True, metavar="ENDPOINT",
                   help="the run's `--zenoh-listen` endpoint as reached from here, e.g. "
                        "tcp/127.0.0.1:7447")
    p.add_argument("--line", required=True, metavar="unix:PATH",
                   help="the socket of QEMU's `-chardev socket,...,server=on` behind its "
                        "`-device usb-serial`")
    p.add_argument("--runs", type=int, default=None,
                   help="serve this many runs, then exit (default: one per scenario given)")
    p.add_argument("--seed", type=int, default=None, help="as given to `hilbench run`")
    p.add_argument("--timeout", type=float, default=120.0, metavar="S",
                   help="give up when the line, the run or its next start is not there "
                        "within this many seconds (default 120)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help="where board.json and each run's board.tlog go (default out/board)")
    p.set_defaults(func=cmd_board)


def cmd_board(args: argparse.Namespace) -> int:
    from hilbench.board.follow import BoardFollower, keep_plugged, summary
    from hilbench.board.line import UsbLine, parse_line_spec

    options.check_run_id(args.run_id)
    options.check_endpoints(args.connect, "--connect")
    if args.timeout <= 0:
        raise BadInput(f"--timeout {args.timeout}: give a positive number of seconds")
    if args.runs is not None and args.runs < 1:
        raise BadInput(f"--runs {args.runs}: give 1 or more")
    scenarios = options.load_scenarios(args.paths)
    runs = args.runs if args.runs is not None else len(scenarios)
    options.check_out_dir(args.out)
    line = UsbLine(parse_line_spec(args.line))
    line.connect(args.timeout)
    follower = BoardFollower(scenarios, args.run_id, line, args.out, args.seed,
                             log=lambda s: print(s, flush=True))
    print(f"board: plugged into {line.path}; waiting for run {args.run_id} at "
          f"{' '.join(args.connect)}", flush=True)
    done = threading.Event()
    threading.Thread(target=keep_plugged, args=(follower, done), daemon=True).start()
    try:
        # One session for every run: each runner opens (and closes) its own listener, and
        # the client follows from one to the next by itself.
        with _reach_run(args.connect, args.timeout) as session:
            follower.attach(session)
            while len(follower.served) + follower.missed < runs:
                if follower.serve(args.timeout) is None:
                    raise BadInput(f"run {args.run_id!r} did not start within "
                                   f"{args.timeout:.0f} s (served {len(follower.served)} of "
                                   f"{runs})")
            _wait_run_gone(session)
            follower.close()
    finally:
        done.set()
        line.close()
        (args.out / "board.json").write_text(json.dumps(summary(follower), indent=1) + "\n")
    return 0


def _reach_run(connect: list[str], timeout: float) -> zenoh.Session:
    """A Zenoh session with the run's runner, tried until `timeout` s have passed."""
    import zenoh

    from hilbench.board.follow import client_config

    deadline = time.monotonic() + timeout
    while True:
        try:
            return zenoh.open(client_config(connect, ATTEMPT_S))
        except zenoh.ZError as exc:
            if time.monotonic() >= deadline:
                raise BadInput(f"--connect {' '.join(connect)}: no run reached within "
                               f"{timeout:.0f} s ({str(exc).split(' at ')[0]}); is "
                               f"`hilbench run --zenoh-listen` up?") from None


def _wait_run_gone(session: zenoh.Session, timeout: float = LINGER_S) -> None:
    """Until the runner's session is gone: pulling the cable sooner would be an unplug in
    the run's last moments (its proxy still reading the port)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (list(session.info.peers_zid())
                                           or list(session.info.routers_zid())):
        time.sleep(0.05)
