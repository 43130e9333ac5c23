"""`hilbench report DIR` and `hilbench replay DIR --controller CMD`."""

from __future__ import annotations

import argparse
from pathlib import Path

from hilbench.cli import EXIT_FAILED, EXIT_OK, BadInput


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `report` and `replay` subcommands."""
    from hilbench.nodes.dut import REFERENCE_DUT

    p = sub.add_parser("report", help="rebuild report.html (and MCAP/.tlog recordings) of an "
                                      "--out folder")
    p.add_argument("dir", type=Path, metavar="DIR", help="a `hilbench run --out` folder")
    p.add_argument("--no-recordings", action="store_true",
                   help="only write report.html, not bus.mcap and ultrasonic.tlog per run")
    p.set_defaults(func=cmd_report)

    r = sub.add_parser("replay", help="replay a recorded run's driver demands against a "
                                      "controller")
    r.add_argument("dir", type=Path, metavar="DIR",
                   help="a run folder (<out>/runs/<run>) or an --out folder (every run in it)")
    r.add_argument("--controller", default=REFERENCE_DUT, metavar="CMD|external",
                   help="DUT command template with {can}, {ultrasonic}, {baud} (default: the "
                        "reference controller)")
    r.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where the replay's results go (default: <DIR>-replay)")
    r.add_argument("--can-backend", choices=("auto", "kernel", "userspace"), default="auto")
    r.set_defaults(func=cmd_replay)


def export_recordings(out_dir: Path) -> list[Path]:
    """Write bus.mcap, and ultrasonic.tlog where the run did not tee one, for every run."""
    from hilbench.recording import export_mcap, export_tlog
    from hilbench.recording.tlog import TLOG_NAME

    written = []
    for run_dir in sorted((out_dir / "runs").glob("*/")):
        if not (run_dir / "bus.jsonl").is_file():
            continue
        written.append(export_mcap(run_dir))
        if not (run_dir / TLOG_NAME).is_file():
            written.append(export_tlog(run_dir))
    return written


def finish_out_dir(out_dir: Path) -> Path | None:
    """After `hilbench run`: MCAP (and .tlog if not teed) per run, then report.html.

    A report that cannot be written must not turn a run's verdicts into a crash: the
    error is printed and None returned; the results and recordings are already on disk.
    """
    import sys

    from hilbench.reports.html import write_report

    try:
        export_recordings(out_dir)
        return write_report(out_dir)
    except (OSError, ValueError) as exc:
        print(f"hilbench: report not written: {exc} (retry with `hilbench report "
              f"{out_dir}`)", file=sys.stderr)
        return None


def cmd_report(args: argparse.Namespace) -> int:
    from hilbench.reports.html import write_report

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


def _runs_to_replay(target: Path) -> list[Path]:
    if (target / "bus.jsonl").is_file():
        return [target]
    if (target / "results.json").is_file():
        runs = sorted(p for p in (target / "runs").glob("*/") if (p / "bus.jsonl").is_file())
        if runs:
            return runs
    raise BadInput(f"{target}: neither a run folder (with bus.jsonl) nor an --out folder "
                   "with recorded runs under runs/")


def cmd_replay(args: argparse.Namespace) -> int:
    from hilbench.nodes.dut import DutCommandError, render_command
    from hilbench.recording.replay import ReplayError, write_replay_scenario
    from hilbench.reports.html import write_report
    from hilbench.reports.junit import write_junit
    from hilbench.reports.results import write_results
    from hilbench.runner import RunOptions, run_scenario
    from hilbench.scenario import ScenarioError, load_scenario

    runs = _runs_to_replay(args.dir)
    controller = None if args.controller == "external" else args.controller
    if controller is not None:
        try:
            render_command(controller, "vcan0", "/dev/null", 230400)
        except DutCommandError as exc:
            raise BadInput(str(exc)) from None
    out = args.out or args.dir.with_name(args.dir.name + "-replay")
    out.mkdir(parents=True, exist_ok=True)
    try:
        scenarios = [load_scenario(write_replay_scenario(r, out / "scenarios")) for r in runs]
    except (ReplayError, ScenarioError, OSError) as exc:
        raise BadInput(str(exc)) from None
    records = []
    for scenario in scenarios:
        print(f"replaying {scenario.name} ({scenario.duration:g} s) ...", flush=True)
        result = run_scenario(scenario, RunOptions(controller=controller, out_dir=out,
                                                   can_backend=args.can_backend))
        records.append(result.as_record())
        write_results(out / "results.json", records)
        print(f"{'PASS' if result.passed else 'FAIL'} {scenario.name}")
        for v in result.verdicts:
            if not v.passed:
                print(f"     {v.name}: {v.detail}")
    write_junit(out / "junit.xml", records)
    print(f"wrote {write_report(out)}")
    return EXIT_OK if all(r["passed"] for r in records) else EXIT_FAILED
