"""Lockstep runs of one command side by side: one worker process per core.

A lockstep run is exact whatever else the machine does (its time is virtual), so the
scenarios of one `hilbench run` may run at once, each in its own worker process with its
own CAN world, DUT and Zenoh session, and give the recordings and verdicts they give one
at a time. Real-time runs never do: their timing is judged, and runs sharing the cores
would judge each other's load.

Results come back in the scenarios' order, so results.json, the console and the report
read as they do for one run at a time. A stop signal (SIGINT, SIGTERM) is the main
process's to handle: workers ignore SIGINT (a terminal sends it to the whole group) and
turn SIGTERM, which the main process sends them when it is stopped, into the same clean
stop as a run in the main process (the DUT's processes ended, the hub closed).
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import pickle
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

from hilbench.errors import BadInput

if TYPE_CHECKING:
    from hilbench.runner import RunOptions, RunResult
    from hilbench.scenario import Scenario


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def why_one_at_a_time(clock: str, controller: str | None, live: bool, remote_nodes: bool,
                      fixed_can: bool, endpoints: bool, serial_port: bool) -> str | None:
    """Why these runs must go one at a time (None: they may run side by side)."""
    if clock != "lockstep":
        return "real-time runs are judged on their timing, which runs beside them would load"
    if controller is None:
        return "an external controller is one process, started once, for one run at a time"
    if live:
        return "the live view shows one run at a time"
    if remote_nodes:
        return "remote nodes join one run at a time"
    if fixed_can:
        return "--can names one set of interfaces, which runs side by side would share"
    if endpoints:
        return "--zenoh-listen/--zenoh-connect endpoints can be bound by one run at a time"
    if serial_port:
        return "a serial port is one board, for one run at a time"
    return None


#: How long idle_cores() watches the machine before a command picks its number of jobs.
IDLE_SAMPLE_S = 0.1


class CpuSample(NamedTuple):
    """One look at the machine: idle and total jiffies of all CPUs (/proc/stat), this
    process's own CPU seconds, and when."""

    idle: int
    total: int
    own_s: float
    at: float


def cpu_sample() -> CpuSample | None:
    """The machine now, or None where there is no /proc/stat. A command takes one as it
    starts, so that `idle_cores` looks at the machine while the command starts up."""
    try:
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    times = os.times()
    return CpuSample(fields[3] + (fields[4] if len(fields) > 4 else 0), sum(fields),
                     times.user + times.system, time.monotonic())


def idle_cores(sample_s: float = IDLE_SAMPLE_S, since: CpuSample | None = None) -> int:
    """Cores nobody else is using now (at least 1), seen over at least `sample_s`: from
    `since` (a `cpu_sample()` the command took as it started), or from now.

    Side by side, lockstep runs hand work to each other's processes thousands of times a
    second; a core that someone else keeps busy turns each hand-over into a wait for a time
    slice. On this 2-core VM with an emulated guest holding one core, two maze trials side
    by side took 11.4 s each against 4.0 s one at a time; on the idle machine, 5.0 s each.
    The load average would say the same a minute late (a suite's previous command still
    counts in it); a tenth of a second of /proc/stat says it now. This process's own CPU
    (its start-up, while it looked from `since`) is not someone else's load."""
    before = since or cpu_sample()
    if before is None:
        try:
            return max(1, cores() - int(os.getloadavg()[0] + 0.5))
        except OSError:
            return cores()
    time.sleep(max(0.0, sample_s - (time.monotonic() - before.at)))
    after = cpu_sample()
    return free_cores(before, after, cores()) if after is not None else cores()


def free_cores(before: CpuSample, after: CpuSample, of: int) -> int:
    """Of `of` cores, how many nobody but this process used between the two samples (at
    least 1): the idle share, with this process's own CPU counted as idle."""
    idle, total = after.idle - before.idle, after.total - before.total
    if total <= 0:
        return of
    own = (after.own_s - before.own_s) * _TICKS_PER_S
    free = idle + min(max(0.0, own), total - idle)
    return max(1, min(of, int(of * free / total + 0.5)))


#: /proc/stat's unit (USER_HZ).
_TICKS_PER_S = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def spread(runs: int, idle: int) -> int:
    """Runs at once for `runs` lockstep runs on `idle` free cores: one per core, or the
    fewest more (at most twice as many) with which no round of runs leaves a core idle.

    Runs of one command take about as long each. Three on two cores, one per core, take
    two rounds of one run's wall time, the second on one core; all three at once take 1.5
    rounds' worth, because a lockstep run is exact however its process is scheduled and
    its settles give way when the cores are shared (lockstep/spin.py)."""
    idle = max(1, idle)
    if runs <= idle:
        return max(1, runs)
    for jobs in range(idle, 2 * idle + 1):
        if runs % jobs == 0 or runs % jobs >= idle:
            return jobs
    return idle


def choose_jobs(requested: int | None, scenarios: int, why_not: str | None,
                since: CpuSample | None = None) -> int:
    """How many runs go at once: `requested` (--jobs), or by default `spread` over the idle
    cores (seen from `since`, as in `idle_cores`) when the runs may share the machine. A
    --jobs above 1 that cannot be honoured is bad input."""
    if requested is not None:
        if requested < 1:
            raise BadInput(f"--jobs {requested}: give 1 or more")
        if requested > 1 and why_not is not None:
            raise BadInput(f"--jobs {requested}: these runs go one at a time ({why_not}); "
                           "drop --jobs or use --clock lockstep without it")
        return min(requested, max(1, scenarios))
    if why_not is not None or scenarios <= 1:
        return 1  # one run needs no look at the machine (idle_cores takes 0.1 s)
    return spread(scenarios, idle_cores(since=since))


def _worker_init() -> None:
    from hilbench.interrupt import stop_on_signals

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # stays ignored in the block below
    # SIGTERM from the main process stops the worker's run cleanly (Interrupted), as in a
    # command's main thread; the block stays open for the worker's whole life.
    stop_on_signals().__enter__()


def _run_in_worker(scenario: Scenario, opts: RunOptions) -> RunResult:
    from hilbench.runner import run_scenario

    try:
        return run_scenario(scenario, opts, None)
    except BaseException as exc:
        raise _portable(exc) from None


def _portable(exc: BaseException) -> BaseException:
    """`exc` as it can cross back to the main process: itself when pickle round-trips it,
    else its message in a type that does (bad input stays bad input: exit 2)."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # any failure to pickle or unpickle: not portable
        kind = BadInput if isinstance(exc, BadInput) else RuntimeError
        return kind(f"{type(exc).__name__}: {exc}" if kind is RuntimeError else str(exc))


class RunPool:
    """Worker processes that run scenarios, at most `jobs` at once; results in order."""

    def __init__(self, jobs: int) -> None:
        # Fork while this process has one thread (nothing started yet): the workers then
        # share the bench's imports instead of paying ~1 s each to import them again.
        method = "fork" if threading.active_count() == 1 else "spawn"
        self.jobs = jobs
        self._pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=jobs, mp_context=multiprocessing.get_context(method),
            initializer=_worker_init)
        self._futures: list[concurrent.futures.Future[RunResult]] = []
        #: Every run has been handed to a worker (submit_after_runs may go).
        self.all_started = False

    def submit_all(self, work: Sequence[tuple[Scenario, RunOptions]]
                   ) -> Iterator[Callable[[], RunResult]]:
        """Yields, in order, a call that waits for that run's result (and raises what the
        run raised). A run is handed to a worker only when one is free, never queued ahead
        (the executor would start a queued run even after a stop)."""
        work = list(work)
        futures = self._futures

        def fill() -> None:
            while len(futures) < len(work) and sum(not f.done() for f in futures) < self.jobs:
                futures.append(self._pool.submit(_run_in_worker, *work[len(futures)]))
            self.all_started = len(futures) == len(work)

        def waiter(i: int) -> Callable[[], RunResult]:
            def wait() -> RunResult:
                fill()
                while not futures[i].done():
                    concurrent.futures.wait([f for f in futures if not f.done()],
                                            return_when=concurrent.futures.FIRST_COMPLETED)
                    fill()
                return futures[i].result()
            return wait

        for i in range(len(work)):
            yield waiter(i)

    def submit_after_runs(self, fn: Callable[..., Any], *args: Any
                          ) -> concurrent.futures.Future[Any] | None:
        """Run `fn(*args)` in a worker that a run has left free, once every run has been
        handed out (no run waits for it); None before then."""
        if not self.all_started:
            return None
        return self._pool.submit(fn, *args)

    def stop(self) -> None:
        """Stop the running runs cleanly (SIGTERM each worker: its run ends as a stopped
        run does) and wait for the workers; nothing new starts."""
        for process in list(getattr(self._pool, "_processes", {}).values()):
            if process.is_alive():
                os.kill(process.pid, signal.SIGTERM)
        self._pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
