"""`hilbench report DIR`: rebuild report.html and each run's recordings."""

from __future__ import annotations

import argparse
from pathlib import Path

from hilbench.errors import EXIT_OK, BadInput


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Add `hilbench report DIR`."""
    p = subparsers.add_parser("report", help="rebuild report.html (and MCAP/.tlog recordings) "
                                      "of an --out folder")
    p.add_argument("dir", type=Path, metavar="DIR", help="a `hilbench run --out` folder")
    p.add_argument("--no-recordings", action="store_true",
                   help="only write report.html, not bus.mcap and ultrasonic.tlog per run")
    p.set_defaults(func=cmd_report)


def cmd_report(args: argparse.Namespace) -> int:
    from hilbench.reports.html import write_report
    from hilbench.reports.outdir import export_recordings

    if not (args.dir / "results.json").is_file():
        raise BadInput(f"{args.dir}: no results.json here; pass the --out folder of a "
                       "`hilbench run`")
    try:
        if not args.no_recordings:
            for path in export_recordings(args.dir):
                print(f"wrote {path}")
        path = write_report(args.dir)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    print(f"wrote {path}")
    return EXIT_OK
