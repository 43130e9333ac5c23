"""`hilbench campaign FILE`: run a fault-injection campaign, resume it, summarise it."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from hilbench.commands import options
from hilbench.errors import EXIT_FAILED, EXIT_OK, BadInput
from hilbench.security.options import add_network_security, check_scheduler, dask_security

if TYPE_CHECKING:
    from concurrent.futures import Executor

    from rich.console import Console

SUMMARY_FILE = "summary.json"


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("campaign", help="run a fault-injection campaign (resumable)")
    p.add_argument("file", type=Path, metavar="FILE", help="campaign file (TOML)")
    p.add_argument("--workers", type=int, default=2, metavar="N",
                   help="runs side by side on this machine (default 2)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="run on an existing Dask distributed cluster instead")
    add_network_security(p)
    p.add_argument("--launcher", choices=("fork", "exec"), default=None,
                   help="how a run process starts: forked from a warm fork server (default "
                        "with --workers) or a fresh interpreter (default, and the only choice, "
                        "with --scheduler)")
    options.add_controller(p, default="")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="campaign folder: store, run folders, campaign.html "
                        "(default: out/campaign-<name>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the campaign already in --out (skips finished runs)")
    p.add_argument("--minimise", type=int, default=1, metavar="N",
                   help="minimise the first N failing runs (default 1; 0 for none)")
    p.add_argument("--minimise-budget", type=int, default=12, metavar="RUNS",
                   help="probe runs allowed per minimisation (default 12)")
    p.add_argument("--plan", action="store_true", help="print the planned runs and exit")
    p.add_argument("--summary-only", action="store_true",
                   help="summarise what the store holds without running anything")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_campaign)


def _load(args: argparse.Namespace):
    from hilbench.campaign.design import plan
    from hilbench.campaign.spec import CampaignError, load_campaign

    if args.workers < 1:
        raise BadInput(f"--workers must be >= 1 (got {args.workers})")
    if args.minimise < 0:
        raise BadInput(f"--minimise {args.minimise}: give 0 (none) or more failing runs")
    if args.minimise_budget < 1:
        raise BadInput(f"--minimise-budget {args.minimise_budget}: give 1 or more probe runs")
    try:
        campaign = load_campaign(args.file)
        plan(campaign)  # a design that cannot be planned (grid over budget) is bad input too
    except CampaignError as exc:
        raise BadInput(str(exc)) from None
    if args.controller == "external":
        raise BadInput("--controller external: a campaign starts the controller for each of "
                       "its runs; a controller you start yourself fits `hilbench run` only "
                       "(give the campaign a command template, or leave it out for the "
                       "reference controller)")
    if args.controller:  # the command line's build wins over the file's [run] controller
        from dataclasses import replace

        from hilbench.nodes.dut import DutCommandError, render_command

        try:
            render_command(args.controller, "vcan0", "/dev/null", 230400)
        except DutCommandError as exc:
            raise BadInput(str(exc)) from None
        campaign = replace(campaign, controller=args.controller)
    return campaign


def _executor(address: str | None, args: argparse.Namespace) -> Executor | None:
    if address is None:
        return None
    check_scheduler(args, address)
    try:
        from distributed import Client
    except ImportError:
        raise BadInput("--scheduler needs dask.distributed: pip install 'dask[distributed]'"
                       ) from None
    try:
        client = Client(address, timeout="10s", security=dask_security(args.tls))
    except (OSError, TimeoutError, ValueError) as exc:
        raise BadInput(f"--scheduler {address}: cannot reach the Dask scheduler ({exc}); "
                       f"start one with `dask scheduler` and workers with `dask worker "
                       f"{address}`") from None
    return client.get_executor(pure=False)


def _launcher(args: argparse.Namespace) -> str:
    from hilbench.campaign.fork_server import EXEC, FORK

    if args.scheduler is not None:
        if args.launcher == FORK:
            raise BadInput("--launcher fork cannot be used with --scheduler: Dask workers are "
                           "daemonic processes and may not fork runs; use --launcher exec")
        return EXEC
    return args.launcher or FORK


def _print_plan(campaign) -> int:
    from hilbench.campaign.design import fault_arg, plan

    runs = plan(campaign)
    for r in runs:
        print(f"{r.key}\t{r.scenario.name}\t{r.driver.name}\tseed {r.seed}\t"
              f"{fault_arg(r.fault) if r.fault else 'no fault'}")
    print(f"{len(runs)} runs ({campaign.design} design, budget {campaign.budget})")
    return EXIT_OK


def _progress_start(campaign, out: Path) -> tuple[int, int]:
    from hilbench.campaign.design import plan
    from hilbench.campaign.engine import store_path
    from hilbench.campaign.store import CampaignStore

    planned = len(plan(campaign))
    if not store_path(out).exists():
        return planned, 0
    with CampaignStore(store_path(out)) as store:
        return planned, len(store.finished_keys())


def _run(campaign, args: argparse.Namespace, out: Path, console: Console) -> None:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from hilbench.campaign.engine import run_campaign
    from hilbench.campaign.execute import CRASHED
    from hilbench.campaign.store import StoreMismatch

    _launcher(args)  # a bad combination exits 2 before anything starts
    executor = _executor(args.scheduler, args)
    tally = {"fail": 0, "crashed": 0}
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("[red]{task.fields[fail]} failing[/] {task.fields[crashed]} crashed"),
               TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
    planned, done = _progress_start(campaign, out)
    with Progress(*columns, console=console, disable=args.no_progress) as bar:
        # Start at what a resumed store holds, so the ETA is the speed of this start only.
        task = bar.add_task(campaign.name, total=planned, completed=done, fail=0, crashed=0)

        def on_outcome(outcome, final, finished, planned) -> None:
            from hilbench.campaign.summary import controller_failed

            if outcome.record is not None and controller_failed(outcome.record):
                tally["fail"] += 1
            if outcome.status == CRASHED:
                tally["crashed"] += 1
                console.print(f"[yellow]{outcome.key}: {outcome.error.splitlines()[0]}"
                              f"{'' if final else ' (retrying once)'}[/]")
            bar.update(task, completed=finished, total=planned, **tally)

        try:
            result = run_campaign(campaign, out, executor=executor, workers=args.workers,
                                  on_outcome=on_outcome, launcher=_launcher(args))
        except StoreMismatch as exc:
            raise BadInput(str(exc)) from None
    if result.already_done:
        console.print(f"resumed: {result.already_done} runs were already recorded")
    console.print(f"{result.ran} attempts made; {result.finished}/{result.planned} runs "
                  f"recorded in {out}")


def _minimise(campaign, summary, out: Path, count: int, budget: int, console: Console,
              launcher: str) -> list:
    from hilbench.campaign.design import plan
    from hilbench.campaign.execute import make_task
    from hilbench.campaign.minimise import minimise

    by_key = {r.key: r for r in plan(campaign)}
    cases = []
    for f in [f for f in summary.failing if f.cls == "fail"]:
        run = by_key.get(f.key)
        if len(cases) >= count or run is None or run.fault is None:
            continue
        console.print(f"minimising {f.key} ({budget} probe runs at most) ...")
        m = minimise(make_task(run, campaign, out, launcher=launcher), run.fault,
                     out / "minimised", budget)
        console.print(f"  {m.original} for {m.original_duration:g} s -> {m.fault} for "
                      f"{m.duration:g} s ({len(m.probes)} probes, "
                      f"{'confirmed failing' if m.confirmed else 'NOT confirmed'}): "
                      f"{m.scenario_file}")
        cases.append(m)
    return cases


def _print_summary(summary, console: Console) -> None:
    from rich.table import Table

    t = Table(title="failure rate per factor (timing-degraded runs kept apart)")
    for col in ("factor", "level", "runs", "fail", "timing", "crashed", "rate", "95% CI"):
        # Fold, not truncate: "<fault>.<field>" factor names are long.
        t.add_column(col, justify="left" if col in ("factor", "level") else "right",
                     overflow="fold")
    for r in [summary.overall, *summary.rates]:
        t.add_row(r.factor, r.level, str(r.runs), str(r.failed), str(r.timing), str(r.crashed),
                  f"{100 * r.rate:.0f}%", f"{100 * r.ci_low:.0f}-{100 * r.ci_high:.0f}%")
    console.print(t)
    for f in summary.failing:
        why = "; ".join(f"{v['name']}: {v['detail']}" for v in f.verdicts)
        console.print(f"[{'red' if f.cls == 'fail' else 'yellow'}]{f.cls.upper()}[/] {f.key}: "
                      f"{why}\n    fault: {f.fault_arg or 'none'}\n    reproduce: {f.reproduce}",
                      soft_wrap=True)
    for c in summary.crashed:
        console.print(f"[red]CRASHED[/] {c['key']} ({c['attempts']} attempts)")


def cmd_campaign(args: argparse.Namespace) -> int:
    if not (args.plan or args.summary_only):
        from hilbench.campaign.fork_server import FORK, warm_fork_server

        if _launcher(args) == FORK:
            # First of all: its preload then overlaps the imports and planning below.
            warm_fork_server()
    from rich.console import Console

    from hilbench.campaign.engine import store_path
    from hilbench.campaign.page import write_page
    from hilbench.campaign.store import CampaignStore
    from hilbench.campaign.summary import summarise
    from hilbench.interrupt import Interrupted

    stopped: Interrupted | None = None
    campaign = _load(args)
    if args.plan:
        return _print_plan(campaign)
    out = args.out or Path("out") / f"campaign-{campaign.name}"
    from hilbench.commands.options import check_out_dir, check_path

    check_path(out, "--out")
    if not args.summary_only:
        check_out_dir(out, "--out")
    console = Console(stderr=True)
    store_file = store_path(out)
    if not args.summary_only:
        if store_file.exists() and not args.resume:
            with CampaignStore(store_file) as store:
                if store.finished_keys():
                    raise BadInput(f"{out} already holds campaign runs; pass --resume to "
                                   f"continue it or choose another --out")
        from hilbench.long_lived import freeze_long_lived

        freeze_long_lived()  # the imports and the campaign: they last as long as the command
        try:
            _run(campaign, args, out, console)
        except Interrupted as exc:
            stopped = exc
    elif not store_file.exists():
        raise BadInput(f"--out {out}: no campaign store ({store_file.name}) to summarise")
    with CampaignStore(store_file) as store:
        summary = summarise(campaign.name, store.plan(), store.final_runs())
    _print_summary(summary, console)
    if stopped is not None:  # what the store holds is summarised; the rest is for --resume
        (out / SUMMARY_FILE).write_text(json.dumps(summary.as_dict(), indent=2),
                                        encoding="utf-8")
        write_page(summary, out, [])
        raise Interrupted(stopped.signum, f"{summary.finished} of {summary.planned} runs are "
                                          f"recorded in {out}; continue with `hilbench campaign "
                                          f"{args.file} --out {out} --resume`")
    cases = [] if args.summary_only else _minimise(campaign, summary, out, args.minimise,
                                                   args.minimise_budget, console,
                                                   _launcher(args))
    data = summary.as_dict()
    data["minimised"] = [{"key": m.key, "original": m.original, "fault": m.fault,
                          "duration": m.duration, "probes": len(m.probes),
                          "confirmed": m.confirmed,
                          "scenario_file": str(m.scenario_file)} for m in cases]
    (out / SUMMARY_FILE).write_text(json.dumps(data, indent=2), encoding="utf-8")
    page = write_page(summary, out, cases)
    console.print(f"campaign page: {page}")
    bad = summary.counts["fail"] + summary.counts["timing"] + summary.counts["crashed"]
    return EXIT_FAILED if bad or summary.finished < summary.planned else EXIT_OK
