"""`hilbench history add|show|last-good`: every night's results in one SQLite file."""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

from hilbench.errors import EXIT_FAILED, EXIT_OK, BadInput

if TYPE_CHECKING:
    from rich.console import Console

DEFAULT_PAGE_DIR = Path("out") / "history"


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    from hilbench.history import DEFAULT_DB, DEFAULT_MAX_CASES

    p = subparsers.add_parser("history", help="keep every night's results; draw them over time")
    verbs = p.add_subparsers(dest="verb", required=True, metavar="add|show|last-good")

    add = verbs.add_parser("add", help="append a run or campaign folder as one night")
    add.add_argument("dir", type=Path, metavar="DIR",
                     help="a `hilbench run --out` folder or a campaign folder")
    add.add_argument("--build", default=None, metavar="NAME",
                     help="the build's name (default: binary name, hash and options)")
    add.add_argument("--suite", default=None, metavar="NAME",
                     help="which nightly suite this is (default: the campaign's name, or the "
                          "folder the scenario files share, e.g. safety)")
    add.add_argument("--time", default=None, metavar="ISO",
                     help="when the night ran, e.g. 2025-03-01T02:00 (default: when its "
                          "results were written)")

    show = verbs.add_parser("show", help="write history.html: verdicts and metrics over time")
    show.add_argument("--out", type=Path, default=DEFAULT_PAGE_DIR, metavar="DIR",
                      help=f"where history.html goes (default: {DEFAULT_PAGE_DIR})")
    show.add_argument("--suite", default=None, metavar="NAME", help="only this suite")
    show.add_argument("--last", type=int, default=None, metavar="N",
                      help="only the last N entries")
    show.add_argument("--case", default=None, metavar="TEXT",
                      help="only cases whose label contains TEXT (e.g. 'ahead seed 0')")
    show.add_argument("--max-cases", type=int, default=DEFAULT_MAX_CASES, metavar="N",
                      help=f"cases drawn one by one at most (default {DEFAULT_MAX_CASES}; "
                           f"changed and flaky first)")

    good = verbs.add_parser("last-good", help="print the folder of the latest night with no "
                                               "failed run (exit 1 if there is none)")
    good.add_argument("--suite", default=None, metavar="NAME", help="only this suite")

    for sub in (add, show, good):
        sub.add_argument("--db", type=Path, default=DEFAULT_DB, metavar="FILE",
                         help=f"the history database (default: {DEFAULT_DB})")
    p.set_defaults(func=cmd_history)


def _time(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        t = datetime.fromisoformat(text)
    except ValueError:
        raise BadInput(f"--time {text!r}: give an ISO date and time, e.g. 2025-03-01T02:00"
                       ) from None
    return t.timestamp()


def _add(args: argparse.Namespace, console: Console) -> int:
    from hilbench.compare.sides import SideError, load_side
    from hilbench.history.page import when
    from hilbench.history.store import HistoryDB, HistoryError

    try:
        side = load_side(args.dir)
    except SideError as exc:
        raise BadInput(str(exc)) from None
    if not side.runs:
        raise BadInput(f"{args.dir}: no finished runs to add")
    try:
        with HistoryDB(args.db) as db:
            e = db.add(side, suite=args.suite, build_name=args.build, when=_time(args.time))
    except HistoryError as exc:
        raise BadInput(str(exc)) from None
    hashed = [b for b in side.builds.values() if b.hashed_now]
    if hashed:
        console.print(f"[yellow]note[/]: {', '.join(b.name for b in hashed)}: the records did "
                      f"not name the binary's hash; hashed the binary as it is now")
    console.print(f"added {args.dir} to {args.db}: entry {e.id}, suite {e.suite}, build "
                  f"{e.build_name}, {when(e.time)}, {e.runs} runs, {e.failed} failed",
                  soft_wrap=True, highlight=False)
    return EXIT_OK


def _show(args: argparse.Namespace, console: Console) -> int:
    from hilbench.history.page import write_page
    from hilbench.history.store import HistoryDB, HistoryError
    from hilbench.history.view import load_view

    for name in ("last", "max_cases"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise BadInput(f"--{name.replace('_', '-')} {value}: give 1 or more")
    try:
        with HistoryDB(args.db, create=False) as db:
            if args.suite is not None and args.suite not in db.suites():
                raise BadInput(f"--suite {args.suite}: not in {args.db} (suites: "
                               f"{', '.join(db.suites()) or 'none'})")
            view = load_view(db, args.suite, args.last, args.case)
    except HistoryError as exc:
        raise BadInput(str(exc)) from None
    page = write_page(view, args.out, f"hilbench history: {args.db.name}", args.max_cases)
    for c in view.changed:
        for ch in c.changes:
            console.print(f"[{'red' if ch.cls_after == 'fail' else 'green'}]CHANGED[/] "
                          f"{c.key.label()}: {ch.cls_before} -> {ch.cls_after} "
                          f"({ch.build_before} -> {ch.build_after})", soft_wrap=True,
                          highlight=False)
    for c in view.flaky:
        for build, t in c.flaky.items():
            if t.flaky:
                console.print(f"[yellow]FLAKY[/] {c.key.label()}: {build} {t.text()}",
                              soft_wrap=True, highlight=False)
    console.print(f"{len(view.entries)} entries, {len(view.cases)} cases, {len(view.changed)} "
                  f"changed, {len(view.flaky)} flaky; page {page}", highlight=False)
    return EXIT_OK


def _last_good(args: argparse.Namespace) -> int:
    from hilbench.history.store import HistoryDB, HistoryError

    try:
        with HistoryDB(args.db, create=False) as db:
            e = db.last_good(args.suite)
    except HistoryError as exc:
        raise BadInput(str(exc)) from None
    if e is None:
        return EXIT_FAILED
    print(e.source)
    return EXIT_OK


def cmd_history(args: argparse.Namespace) -> int:
    from rich.console import Console

    console = Console(stderr=True)
    if args.verb == "add":
        return _add(args, console)
    if args.verb == "show":
        return _show(args, console)
    return _last_good(args)
