"""`hilbench init DIR`: write a starting layout for a controller team's tests."""

from __future__ import annotations

import argparse
from pathlib import Path

from hilbench.errors import EXIT_OK, BadInput


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Add `hilbench init DIR`."""
    p = subparsers.add_parser("init", help="write a starting layout for your controller's "
                                           "tests: a scenario, a campaign, a nightly script")
    p.add_argument("dir", type=Path, metavar="DIR", help="folder to write (created if needed)")
    p.set_defaults(func=cmd_init)


def cmd_init(args: argparse.Namespace) -> int:
    from hilbench.project.init import ProjectExists, write_project

    try:
        written = write_project(args.dir)
    except ProjectExists as exc:
        raise BadInput(str(exc)) from None
    except OSError as exc:
        raise BadInput(f"{args.dir}: cannot write here ({exc.strerror}); choose another "
                       "folder") from None
    for path in written:
        print(f"wrote {path}")
    print(f"next: cd {args.dir} && hilbench run scenarios --clock lockstep  (see README.md)")
    return EXIT_OK
