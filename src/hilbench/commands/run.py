"""`hilbench run PATH...`: run scenario files or folders against a controller."""

from __future__ import annotations

import argparse
import errno
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hilbench.commands import options
from hilbench.errors import EXIT_FAILED, EXIT_OK, BadInput
from hilbench.security.options import add_network_security, check_network, network_record

if TYPE_CHECKING:
    from rich.console import Console

    from hilbench.runner import RunResult

DEFAULT_OUT = Path("out")
#: Wall seconds between two updates of a run's progress line.
PROGRESS_EVERY_S = 0.1


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="run scenario files or folders against a DUT")
    p.add_argument("paths", nargs="+", metavar="PATH", help="scenario files or folders")
    options.add_controller(p)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                   help="where results.json, junit.xml and recordings go (default: out)")
    p.add_argument("--junit", type=Path, default=None, metavar="FILE",
                   help="also write the JUnit XML here")
    p.add_argument("--mcap", action="store_true",
                   help="also write each run's bus.mcap (Foxglove) now; by default it is made "
                        "on demand by `hilbench report DIR`")
    p.add_argument("--seed", type=int, default=None, help="override every scenario's seed")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="runs at once (default: in lockstep, one per core idle when the "
                        "command starts, or a few more where that would leave a core idle in "
                        "the last round; in real time, one): lockstep runs side by side give "
                        "the recordings they give one at a time")
    options.add_can_backend(p)
    options.add_clock(p)
    options.add_live(p)
    options.add_dut_limits(p)
    p.add_argument("--can", default=None, metavar="IFACE",
                   help="CAN interface name (default: vcan0 in a private namespace)")
    p.add_argument("--ultrasonic", default="emulated",
                   metavar="emulated|simavr[:IMAGE]|serial:DEV[@BAUD]",
                   help="the ring board: the Python emulator (default), the board's own "
                        "ATmega2560 firmware on simavr, or a real board on a serial port")
    p.add_argument("--baud", type=int, default=230400)
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="let other processes join this run's Zenoh bus, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--remote-node", action="append", default=[], metavar="NAME",
                   help="a node that another process runs (`hilbench node NAME`)")
    add_network_security(p)
    p.add_argument("--run-id", default=None, help="fix the run's Zenoh key prefix hil/<id>")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:TARGET@START+DUR,k=v",
                   help="add a fault to every run (see src/hilbench/faults/README.md)")
    p.add_argument("--repeat-degraded", type=int, default=1, metavar="N",
                   help="repeat a real-time run that fell behind the wall clock "
                        "(TIMING_DEGRADED: not evidence either way) up to N times (default 1; "
                        "the record lists the attempts it discarded; never with --remote-node)")
    p.set_defaults(func=cmd_run)


def _check_ultrasonic(value: str) -> None:
    if value == "emulated":
        return
    from hilbench.nodes.simavr_ring import SimavrSpecError, is_simavr_spec, parse_simavr_spec

    if is_simavr_spec(value):
        try:
            parse_simavr_spec(value)
        except SimavrSpecError as exc:
            raise BadInput(str(exc)) from None
        return
    from hilbench.nodes.serial_proxy import SerialSpecError, parse_serial_spec

    try:
        parse_serial_spec(value)
    except SerialSpecError as exc:
        raise BadInput(str(exc)) from None


def _faults(args: argparse.Namespace, scenarios: list) -> list[dict]:
    """Parse --fault and validate every scenario's [[faults]] now, so bad specs exit 2."""
    if not args.fault and not any(s.faults for s in scenarios):
        return []
    from hilbench.faults.spec import FaultSpecError, parse_fault_arg, validate_specs

    try:
        extra = [parse_fault_arg(text) for text in args.fault]
        validate_specs(extra, "--fault")
    except FaultSpecError as exc:
        raise BadInput(str(exc)) from None
    for s in scenarios:
        try:
            validate_specs(list(s.faults), "faults")
        except FaultSpecError as exc:
            raise BadInput(f"{s.path}: {exc}") from None
    return extra


def _degraded_attempt(result: RunResult) -> dict[str, Any]:
    """What results.json keeps of a run repeated for TIMING_DEGRADED."""
    lateness = result.timing["lateness_ms"]
    return {"run_id": result.run_id, "wall_s": result.wall_s,
            "max_ms": max(s["max_ms"] for s in lateness.values()),
            "verdicts": {v.name: v.passed for v in result.verdicts}}


def _check_distinct_names(scenarios: list) -> None:
    """Runs live in runs/<name>-seed<N>: two scenarios of one name would share a folder."""
    first: dict[str, Path] = {}
    for s in scenarios:
        if s.name in first and first[s.name] != s.path:
            raise BadInput(f"{first[s.name]} and {s.path} are both scenario {s.name!r}: their "
                           "runs would overwrite each other in --out; give one a different "
                           "`name` (or file name), or run them with separate --out folders")
        first.setdefault(s.name, s.path)


def _check_options(args: argparse.Namespace) -> None:
    """What the parser's types cannot check, before anything is loaded or started."""
    options.check_seed(args.seed)
    options.check_baud(args.baud)
    options.check_can_name(args.can)
    options.check_run_id(args.run_id)
    options.check_endpoints(args.zenoh_listen, "--zenoh-listen")
    options.check_endpoints(args.zenoh_connect, "--zenoh-connect")


def cmd_run(args: argparse.Namespace) -> int:
    from hilbench.run_pool import choose_jobs, cpu_sample, why_one_at_a_time

    started = cpu_sample()  # the look at idle cores overlaps the start-up below
    from rich.console import Console

    from hilbench.interrupt import Interrupted
    from hilbench.nodes.dut import DutCommandError, render_command
    from hilbench.reports.junit import write_junit
    from hilbench.security.roles import RUNNER_ROLE

    _check_options(args)
    scenarios = options.load_scenarios(args.paths)
    _check_distinct_names(scenarios)
    if args.repeat_degraded < 0:
        raise BadInput(f"--repeat-degraded {args.repeat_degraded}: give 0 (never) or more")
    _check_ultrasonic(args.ultrasonic)
    options.check_pace(args.pace, args.clock)
    check_network(args, args.zenoh_listen, args.zenoh_connect, RUNNER_ROLE,
                  "--zenoh-listen", "--zenoh-connect")
    extra_faults = _faults(args, scenarios)
    limits = options.dut_limits(args)
    controller = None if args.controller == "external" else args.controller
    if controller is not None:
        try:
            render_command(controller, "vcan0", "/dev/null", args.baud)
        except DutCommandError as exc:
            raise BadInput(str(exc)) from None

    args.jobs = choose_jobs(args.jobs, len(scenarios), why_one_at_a_time(
        args.clock, controller, bool(args.live), bool(args.remote_node), args.can is not None,
        bool(args.zenoh_listen or args.zenoh_connect), args.ultrasonic.startswith("serial:")),
        since=started)
    options.check_out_dir(args.out)
    if args.junit is not None:
        options.check_output_file(args.junit, "--junit")
    console = Console(stderr=True)
    args.out.mkdir(parents=True, exist_ok=True)
    from hilbench.history.build import binary_sha256

    # The build's identity as it was when the runs started (`hilbench compare`, `history`).
    dut_digest = binary_sha256(controller)
    records: list[dict[str, Any]] = []
    built: dict[str, Any] = {}  # report sections already drawn (write_report's `built`)
    live = options.open_live(args.live, args.zenoh_listen)
    try:
        _run_all(args, scenarios, controller, extra_faults, limits, console, records,
                 dut_digest, live, built)
    except Interrupted as exc:
        # The stopped run's DUT and hub were ended on the way out; what finished is kept.
        stopped = {"signal": exc.name, "scenario": exc.detail,
                   "finished_runs": len(records)}
        _write_or_fail(args.out / "results.json", records, stopped)
        write_junit(args.out / "junit.xml", records)
        if len(records) == len(scenarios):  # stopped while the workers drew the report
            raise Interrupted(exc.signum, f"every run had finished; results.json holds them "
                                          f"all ({args.out / 'results.json'}); report.html "
                                          f"was not written (`hilbench report {args.out}` "
                                          "writes it)") from None
        raise Interrupted(exc.signum, f"the run of {exc.detail or 'the first scenario'} was "
                                      f"stopped; results.json holds the {len(records)} that "
                                      f"finished ({args.out / 'results.json'})") from None
    finally:
        if live is not None:
            live.close()
    write_junit(args.out / "junit.xml", records)
    if args.junit is not None:
        write_junit(args.junit, records)
    from hilbench.reports.outdir import finish_out_dir  # report.html (+ MCAP with --mcap)

    finish_out_dir(args.out, mcap=args.mcap, built=built)
    failed = sum(1 for r in records if not r["passed"])
    console.print(f"{len(records) - failed} passed, {failed} failed; results in "
                  f"{args.out / 'results.json'}")
    return EXIT_FAILED if failed else EXIT_OK


def _write_or_fail(path: Path, records: list[dict[str, Any]],
                   interrupted: dict[str, Any] | None = None) -> None:
    """results.json, or a clear error when the disk is full (the previous file stays)."""
    from hilbench.reports.results import write_results

    try:
        write_results(path, records, interrupted)
    except OSError as exc:
        raise BenchOutputError(f"--out {path.parent}: cannot write results.json "
                               f"({exc.strerror}); it still holds the runs before this one "
                               f"({max(0, len(records) - 1)})") from None


#: Errors of the output folder itself: a full disk or quota, read-only, gone.
OUTPUT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.ENOENT,
                           errno.EFBIG})


class BenchOutputError(BadInput):
    """The output folder cannot take more (full disk, removed, read-only). Exits 2."""


class BenchSetupError(BadInput):
    """The bench's own CAN failed where no verdict can say so (the hub gone). Exits 2."""


def _run_all(args: argparse.Namespace, scenarios: list, controller: str | None,
             extra_faults: list, limits: Any, console: Console,
             records: list[dict[str, Any]], dut_digest: Any, live: Any,
             built: dict[str, Any]) -> None:
    """Run the scenarios, one at a time or in worker processes, keeping each record; the
    workers the runs leave free draw the runs' report sections into `built`."""
    from hilbench.interrupt import Interrupted
    from hilbench.run_pool import RunPool
    from hilbench.runner import RunOptions, run_scenario

    opts = RunOptions(controller=controller, out_dir=args.out, seed=args.seed,
                      can_backend=args.can_backend, can_channel=args.can,
                      baud=args.baud, zenoh_listen=args.zenoh_listen,
                      zenoh_connect=args.zenoh_connect, remote_nodes=args.remote_node,
                      run_id=args.run_id, ultrasonic=args.ultrasonic,
                      faults=extra_faults, fault_args=args.fault, clock=args.clock,
                      live=live, pace=args.pace, tls_dir=args.tls, limits=limits)
    n = len(scenarios)
    if args.jobs > 1:
        from hilbench.long_lived import freeze_long_lived
        from hilbench.reports.outdir import finish_run

        freeze_long_lived()  # the imports and the scenarios: they last as long as the command
        pool = RunPool(args.jobs)  # and its workers, forked after, never walk them
        # Each run's recordings exported and its report section drawn by a worker the runs
        # leave free (records[:len(drawing)]), rather than all of them after the last run.
        drawing: list[Any] = []
        try:
            waits = pool.submit_all([(s, opts) for s in scenarios])
            for i, (scenario, wait) in enumerate(zip(scenarios, waits, strict=True), 1):
                with console.status(f"[{i}/{n}] {scenario.name} ({args.jobs} at a time)"):
                    result = _attempt(args, scenario, records, wait)
                _record(args, result, records, dut_digest, [], console, scenario)
                while len(drawing) < len(records) and (future := pool.submit_after_runs(
                        finish_run, records[len(drawing)], args.out, args.mcap)) is not None:
                    drawing.append(future)
            built.update(_drawn(drawing))
        except Interrupted as exc:
            pool.stop()
            raise Interrupted(exc.signum, exc.detail) from None
        finally:
            pool.close()
        return
    for i, scenario in enumerate(scenarios, 1):
        discarded: list[dict] = []
        while True:
            with console.status(f"[{i}/{n}] {scenario.name}") as status:
                progress = _RunProgress(status, f"[{i}/{n}] {scenario.name}",
                                        scenario.duration)

                result = _attempt(args, scenario, records,
                                  lambda s=scenario, p=progress: run_scenario(s, opts, p))
            # A split run is not repeated: its remote nodes left when their run ended.
            repeats = 0 if args.remote_node else args.repeat_degraded
            if not result.timing.get("degraded") or len(discarded) >= repeats:
                break
            discarded.append(_degraded_attempt(result))
            console.print(f"[yellow]TIMING_DEGRADED[/] {scenario.name}: the bench fell behind "
                          f"real time (max {discarded[-1]['max_ms']:.0f} ms late); repeating "
                          f"({len(discarded)}/{repeats})")
        _record(args, result, records, dut_digest, discarded, console, scenario)


def _drawn(futures: list[Any]) -> dict[str, Any]:
    """The report sections the workers drew (by record key); one that failed is left for
    write_report to draw, which says what went wrong if it fails again."""
    out = {}
    for future in futures:
        try:
            key, section = future.result()
        except Exception:  # any failure there: the report draws that run itself
            continue
        out[key] = section
    return out


class _RunProgress:
    """The console's status line of the run in progress: its sim time, at most every
    PROGRESS_EVERY_S of wall time (a lockstep run reports far more often than the line
    redraws, and every update parses its markup)."""

    def __init__(self, status: Any, label: str, duration: float) -> None:
        self.status, self.label, self.duration = status, label, duration
        self._shown = -PROGRESS_EVERY_S

    def __call__(self, t: float) -> None:
        now = time.monotonic()
        if now - self._shown >= PROGRESS_EVERY_S:
            self._shown = now
            self.status.update(f"{self.label}: t = {t:5.1f} / {self.duration:.0f} s")


def _attempt(args: argparse.Namespace, scenario: Any, records: list[dict[str, Any]],
             run: Callable[[], RunResult]) -> RunResult:
    """One run (`run()` runs it or waits for a worker's), with the bench's own failures
    turned into one-line errors that say what results.json holds."""
    import can

    from hilbench.interrupt import Interrupted
    from hilbench.vcan.hubproc import VcanError

    try:
        return run()
    except Interrupted as exc:
        raise Interrupted(exc.signum, scenario.name) from None
    except (can.CanError, VcanError) as exc:
        # The bench's own CAN failed before the run could start (the hub died).
        raise BenchSetupError(
            f"the bench's own CAN failed in the run of {scenario.name} ({exc}); "
            f"that run is not recorded, results.json holds the {len(records)} "
            "before it") from None
    except OSError as exc:
        if exc.errno not in OUTPUT_ERRNOS:
            raise
        why = exc.strerror or str(exc)
        if exc.filename and str(exc.filename) not in why:
            why = f"{exc.filename}: {why}"
        raise BenchOutputError(
            f"--out {args.out}: cannot write the run of {scenario.name} ({why}); "
            + (f"results.json holds the {len(records)} run(s) before it" if records
               else "no run had finished")) from None


def _record(args: argparse.Namespace, result: RunResult, records: list[dict[str, Any]],
            dut_digest: Any, discarded: list[dict], console: Console, scenario: Any) -> None:
    """Keep a finished run: results.json rewritten at once (nothing lost), and one line."""
    from rich.markup import escape

    from hilbench.history.build import DUT_SHA256_FIELD
    from hilbench.reports.results import reproduce_command

    record = result.as_record()
    record["network"] = network_record(args, args.zenoh_listen, args.zenoh_connect)
    record[DUT_SHA256_FIELD] = dut_digest
    from hilbench.hardware_side import HARDWARE

    if HARDWARE in args.remote_node:  # the DUT's binary is on the hardware side's host
        record[DUT_SHA256_FIELD] = result.timing["nodes"].get(HARDWARE, {}).get("dut_sha256")
    if discarded:
        record["degraded_attempts"] = discarded
    records.append(record)
    _write_or_fail(args.out / "results.json", records)  # after every run: nothing lost
    mark = "[green]PASS[/]" if result.passed else "[red]FAIL[/]"
    early = "" if result.ended == "duration reached" else f"; {escape(result.ended)}"
    console.print(f"{mark} {scenario.name} (seed {result.seed}, {result.wall_s:.1f} s; "
                  f"{result.sim_s:g} of {scenario.duration:g} s simulated{early})")
    for v in result.verdicts:
        if not v.passed:
            console.print(f"     [red]{v.name}[/]: {v.detail}")
    if not result.timing.get("judged", True):
        console.print(f"     [yellow]timing not judged[/]: {result.timing['not_judged']}")
    if not result.passed:
        console.print(f"     reproduce: {reproduce_command(record)}")
