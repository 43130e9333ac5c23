"""`hilbench replay DIR --controller CMD`: a recorded run's driver demands against a controller."""

from __future__ import annotations

import argparse
from pathlib import Path

from hilbench.commands import options
from hilbench.errors import EXIT_FAILED, EXIT_OK, BadInput


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Add `hilbench replay DIR`."""
    r = subparsers.add_parser("replay", help="replay a recorded run's driver demands against a "
                                      "controller")
    r.add_argument("dir", type=Path, metavar="DIR",
                   help="a run folder (<out>/runs/<run>) or an --out folder (every run in it)")
    options.add_controller(r)
    r.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where the replay's results go (default: <DIR>-replay)")
    options.add_can_backend(r)
    options.add_clock(r)
    options.add_live(r)
    r.set_defaults(func=cmd_replay)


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
    options.check_pace(args.pace, args.clock)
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
    live = options.open_live(args.live)
    try:
        for scenario in scenarios:
            print(f"replaying {scenario.name} ({scenario.duration:g} s) ...", flush=True)
            result = run_scenario(scenario, RunOptions(
                controller=controller, out_dir=out, can_backend=args.can_backend,
                clock=args.clock, live=live, pace=args.pace))
            records.append(result.as_record())
            write_results(out / "results.json", records)
            print(f"{'PASS' if result.passed else 'FAIL'} {scenario.name}")
            for v in result.verdicts:
                if not v.passed:
                    print(f"     {v.name}: {v.detail}")
    finally:
        if live is not None:
            live.close()
    write_junit(out / "junit.xml", records)
    print(f"wrote {write_report(out)}")
    return EXIT_OK if all(r["passed"] for r in records) else EXIT_FAILED
