"""`hilbench faults`: the fault kinds, and the fault table against a controller."""

from __future__ import annotations

import argparse
from pathlib import Path

from hilbench.commands import options


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Add `hilbench faults list|table`."""
    p = subparsers.add_parser("faults", help="fault kinds (list) and the fault table (table)")
    fsub = p.add_subparsers(dest="faults_command", required=True)
    lp = fsub.add_parser("list", help="every fault kind: channel, targets, PX4 type, parameters")
    lp.set_defaults(func=cmd_list)
    tp = fsub.add_parser("table", help="run the fault scenarios (and each world without its "
                                        "faults) and print the verdict table")
    tp.add_argument("paths", nargs="*", metavar="PATH",
                    help="fault scenarios (default: the built-in src/hilbench/scenarios/faults)")
    tp.add_argument("--out", type=Path, default=Path("out-faults"), metavar="DIR")
    options.add_clock(tp)
    options.add_controller(tp)
    tp.set_defaults(func=cmd_table)


def cmd_list(args: argparse.Namespace) -> int:
    """Print the kinds as a table."""
    from hilbench.faults.spec import kinds_table

    for row in kinds_table():
        print(f"{row['kind']:22s} {row['channel']:10s} {row['px4']:12s} "
              f"targets: {row['targets']}")
        print(f"{'':22s} {row['doc']}")
        if row["params"]:
            print(f"{'':22s} params: {row['params']}")
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    """Run the table; exit 0 (the table is a report: failures in it are findings)."""
    from hilbench.faults.table import FAULT_SCENARIOS, fault_table, markdown
    rows = fault_table(args.paths or [FAULT_SCENARIOS], args.out,
                       args.controller, clock=args.clock)
    print(markdown(rows))
    return 0
