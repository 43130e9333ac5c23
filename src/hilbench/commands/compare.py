"""`hilbench compare BASE CAND`: what got worse from one controller build to the next."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from hilbench.errors import EXIT_FAILED, EXIT_OK, BadInput

if TYPE_CHECKING:
    from rich.console import Console

DEFAULT_OUT = Path("out") / "compare"
COMPARE_JSON = "compare.json"


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    from hilbench.compare.metrics import METRIC_NAMES

    p = subparsers.add_parser(
        "compare", help="compare two builds' run or campaign folders on one plan",
        description="Match the cases of BASE and CAND (scenario, seed, driver, fault); list "
                    "regressions (pass to fail) first with the command that reproduces each "
                    "on either build, then fixes, flaky and one-sided cases; per-metric "
                    "changes against thresholds; per-factor failure rates with Fisher's exact "
                    "test. Exit 0 nothing regressed, 1 something did, 2 bad input.")
    p.add_argument("base", type=Path, metavar="BASE", help="the last good build's folder")
    p.add_argument("cand", type=Path, metavar="CAND", help="the new build's folder")
    p.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="thresholds in TOML ([metrics.NAME] threshold/worse/gate, alpha); "
                        "see src/hilbench/compare/README.md")
    p.add_argument("--threshold", action="append", default=[], metavar="NAME=X",
                   help=f"a metric's threshold (NAME: {', '.join(METRIC_NAMES)})")
    p.add_argument("--gate", action="append", default=[], metavar="NAME",
                   help="a worse change of this metric past its threshold is a regression")
    p.add_argument("--alpha", type=float, default=None, metavar="A",
                   help="significance level of the per-factor test (default 0.05)")
    p.add_argument("--history", type=Path, default=None, metavar="DB",
                   help="also count the two builds' real-time runs in this history database "
                        "when telling flaky from broken")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                   help=f"where compare.html, compare.json and compare-junit.xml go "
                        f"(default: {DEFAULT_OUT})")
    p.add_argument("--junit", type=Path, default=None, metavar="FILE",
                   help="also write the JUnit XML here")
    p.set_defaults(func=cmd_compare)


def _history(path: Path | None, base, cand):
    """The history lookup for both sides' builds, or None."""
    if path is None:
        return None, ""
    from hilbench.history.store import HistoryDB, HistoryError

    try:
        with HistoryDB(path, create=False) as db:
            seen = db.observations({*base.builds, *cand.builds}, (base.path, cand.path))
    except HistoryError as exc:
        raise BadInput(str(exc)) from None
    runs = sum(len(v) for v in seen.values())
    return (lambda fp, key: seen.get((fp, key), ())), f"{path} ({runs} runs of these builds)"


def _print(c, console: Console, out: Path) -> None:
    from rich.markup import escape

    from hilbench.compare.engine import FIXED, FLAKY, INCONCLUSIVE, ONLY_BASE, ONLY_CAND, REGRESSED

    for b, label in ((c.base, "BASE"), (c.cand, "CAND")):
        names = ", ".join(x.name for x in b.builds.values()) or "no build"
        console.print(f"{label}: {b.path} ({b.kind} {b.name}, {len(b.runs)} runs; {names})",
                      soft_wrap=True, highlight=False)
    for r in c.of(REGRESSED):
        console.print(f"[red]REGRESSED[/] {escape(r.key.label())}: {escape(r.why)}",
                      soft_wrap=True)
        for name, detail in r.newly_failing.items():
            console.print(f"    {name}: {escape(detail)}", soft_wrap=True)
        for m in r.metrics:
            if m.flag:
                console.print(f"    {m.name}: {m.base} -> {m.cand} ({m.flag}"
                              f"{', gated' if m.gated else ''})", soft_wrap=True)
        console.print(f"    reproduce on BASE: {escape(r.reproduce_base)}", soft_wrap=True,
                      highlight=False)
        console.print(f"    reproduce on CAND: {escape(r.reproduce_cand)}", soft_wrap=True,
                      highlight=False)
    for status, colour in ((FIXED, "green"), (FLAKY, "yellow"), (INCONCLUSIVE, "yellow"),
                           (ONLY_BASE, "yellow"), (ONLY_CAND, "yellow")):
        for r in c.of(status):
            console.print(f"[{colour}]{status.upper()}[/] {escape(r.key.label())}: "
                          f"{escape(r.why)}", soft_wrap=True)
    for f in c.factors:
        if f.significant:
            console.print(f"[{'red' if f.direction == 'worse' else 'green'}]SIGNIFICANT[/] "
                          f"{f.factor} = {escape(f.level)}: BASE {f.base_failed}/{f.base_runs} "
                          f"failed, CAND {f.cand_failed}/{f.cand_runs} (Fisher p = "
                          f"{f.p_value:.3g} < {c.settings.alpha:g})", soft_wrap=True)
    counts = ", ".join(f"{n} {s}" for s, n in c.counts.items() if n)
    console.print(f"{'REGRESSED' if c.regressed else 'nothing regressed'}: {counts}; "
                  f"page {out}", soft_wrap=True, highlight=False)


def cmd_compare(args: argparse.Namespace) -> int:
    from rich.console import Console

    from hilbench.compare.engine import PlanMismatch, compare
    from hilbench.compare.junit import JUNIT_FILE, write_junit
    from hilbench.compare.metrics import SettingsError, load_settings
    from hilbench.compare.page import write_page
    from hilbench.compare.sides import SideError, load_side

    try:
        settings = load_settings(args.config, args.threshold, args.gate, args.alpha)
    except SettingsError as exc:
        raise BadInput(str(exc)) from None
    sides = []
    for label, path in (("BASE", args.base), ("CAND", args.cand)):
        try:
            sides.append(load_side(path))
        except SideError as exc:
            raise BadInput(f"{label}: {exc}") from None
    base, cand = sides
    lookup, note = _history(args.history, base, cand)
    try:
        result = compare(base, cand, settings, lookup, note)
    except PlanMismatch as exc:
        raise BadInput(f"{args.base} and {args.cand} are not two builds on one plan: {exc}"
                       ) from None
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / COMPARE_JSON).write_text(json.dumps(result.as_dict(), indent=1),
                                         encoding="utf-8")
    write_junit(result, args.out / JUNIT_FILE)
    if args.junit is not None:
        write_junit(result, args.junit)
    page = write_page(result, args.out)
    _print(result, Console(stderr=True), page)
    return EXIT_FAILED if result.regressed else EXIT_OK
