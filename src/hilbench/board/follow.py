"""The host-side ultrasonic board: the emulator, fed by a run it hears over Zenoh.

A run elsewhere (in a guest kernel, on another machine) reads its ring board through
`--ultrasonic serial:DEV`, and DEV is a USB serial adapter whose far end is here. This
follows that run on its Zenoh bus as its remote node `board` (`hilbench run --remote-node
board` waits for it before t = 0): each `run/event` start names the scenario (one of those
given), whose world and chair make a fresh hilbench.nodes.ultrasonic.UltrasonicNode; that
node steps on the run's own `clock` samples, ray-casts from the run's latest `plant/state`
and writes the board's MAVLink stream into the line (hilbench.board.line). So the ranges
the DUT reads are those of the simulated world at the chair's pose in that run: a closed
loop through the adapter and whatever driver reads it.

The board itself pulls its cable for each `sonar_unplug` fault of the scenario: the node's
own unplug path (`ctx.port.set_plugged`) closes the line for the fault's window on the
run's clock and plugs it back at its end. Its scans and cable events go to `sonar/board`,
not `sonar/scan`: what the DUT got is what the run's serial proxy passed on (`sonar/real`).
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from hilbench import bus as keys
from hilbench.board.line import UsbLine
from hilbench.bus import RunBus, run_prefix, zenoh_config
from hilbench.clock import RealTimeClock
from hilbench.faults.base import Channels
from hilbench.faults.injector import make_channels
from hilbench.nodes.base import RunContext
from hilbench.nodes.ultrasonic import UltrasonicNode
from hilbench.remote_watch import declare_alive
from hilbench.scenario import Scenario
from hilbench.world.geometry import World

#: The board's scans and cable events (docs/contracts/zenoh-keys.md).
SONAR_BOARD = "sonar/board"
#: The board's name as a remote node of the run: `hilbench run --remote-node board` holds
#: the run's t = 0 until the board has said it is ready, so it hears the run's start.
BOARD_NODE = "board"
READY_EVERY_S = 0.2
TICK_S = 0.01
#: How long a run may go without a clock sample before the board gives it up as gone.
RUN_SILENT_S = 30.0


class BoardBus(RunBus):
    """The run's bus as the board uses it: the emulator's scans go to `sonar/board`."""

    def put(self, suffix: str, payload: dict[str, Any]) -> None:
        super().put(SONAR_BOARD if suffix == keys.SONAR_SCAN else suffix, payload)


@dataclass
class ServedRun:
    """What the board did for one run."""

    scenario: str
    scans: int = 0
    bytes_written: int = 0
    dropped_bytes: int = 0
    unplugged_at: list[float] = field(default_factory=list)
    plugged_at: list[float] = field(default_factory=list)
    last_t: float = 0.0
    ended: str = ""

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def client_config(connect: Sequence[str], wait_s: float) -> zenoh.Config:
    """A Zenoh client of the run's session that keeps trying until the run listens. When
    that run's runner closes its session the client connects again by itself, to the next
    run's listener, within a retry period: well before that run's nodes have started and
    it announces its start."""
    conf = zenoh_config(connect=connect, mode="client")
    conf.insert_json5("connect/timeout_ms", json.dumps({"client": int(wait_s * 1000)}))
    conf.insert_json5("connect/retry", json.dumps(
        {"period_init_ms": 50, "period_max_ms": 100, "period_increase_factor": 2}))
    return conf


class BoardFollower:
    """Serves runs of `run_id` one after another with the scenarios given."""

    def __init__(self, scenarios: Sequence[Scenario], run_id: str, line: UsbLine,
                 out: Path, seed: int | None = None,
                 log: Callable[[str], None] = lambda _s: None) -> None:
        self.by_name = {s.name: s for s in scenarios}
        self.run_id = run_id
        self.line = line
        self.out = out
        self.seed = seed
        self.log = log
        self.served: list[ServedRun] = []
        #: Set while a run is served (its steps plug and unplug the line).
        self.serving = threading.Event()
        self.missed = 0  # runs under way when the board joined, not served

    def attach(self, session: zenoh.Session) -> None:
        """Listen on the run's keys through `session` (kept for every run served)."""
        self.bus = BoardBus(session, run_prefix(self.run_id))
        self.events = self.bus.queue(keys.RUN_EVENT)
        self.ticks = self.bus.queue(keys.CLOCK)
        # Lives as long as the session: a run that waits for the board sees it leave.
        self.alive = declare_alive(session, run_prefix(self.run_id), BOARD_NODE)

    def serve(self, start_timeout: float) -> ServedRun | None:
        """Wait up to `start_timeout` s for the next run to start, serve it to its end."""
        scenario = self._wait_start(start_timeout)
        if scenario is None:
            return None
        return self._serve(self.bus, scenario, self.events, self.ticks)

    def close(self) -> None:
        bus = getattr(self, "bus", None)
        if bus is not None:
            self.alive.undeclare()
            bus.close()

    def _wait_start(self, timeout: float) -> Scenario | None:
        events, ticks = self.events, self.ticks
        deadline = time.monotonic() + timeout
        missed = False
        while time.monotonic() < deadline:
            self.bus.put(f"node/{BOARD_NODE}/ready", {"t": 0.0, "node": BOARD_NODE})
            try:
                _k, e = events.get(timeout=READY_EVERY_S)
            except queue.Empty:
                if ticks.empty():
                    continue
                # Joined after the start was announced: with one scenario there is no
                # doubt which run this is; with several it cannot be told, so it is missed.
                if len(self.by_name) == 1:
                    return next(iter(self.by_name.values()))
                if not missed:
                    missed = True
                    self.missed += 1
                    self.log("board: a run is under way whose start was not heard; it is "
                             "not served (its DUT gets no ring data)")
                _drain(ticks)
                continue
            if e.get("event") != "start":
                continue
            # Clock samples before this start are of an earlier run.
            _drain(ticks)
            name = e.get("scenario")
            if name not in self.by_name:
                self.log(f"board: run started scenario {name!r}, which was not given "
                         f"({', '.join(sorted(self.by_name))}); not serving it")
                continue
            return self.by_name[name]
        return None

    def _serve(self, bus: BoardBus, scenario: Scenario, events: queue.SimpleQueue,
               ticks: queue.SimpleQueue) -> ServedRun:
        seed = scenario.seed if self.seed is None else self.seed
        unplugs = [dict(f) for f in scenario.faults if f.get("kind") == "sonar_unplug"]
        run_dir = self.out / scenario.name
        run_dir.mkdir(parents=True, exist_ok=True)
        ctx = RunContext(bus=bus, run_dir=run_dir, scenario=scenario, seed=seed,
                         port=self.line, clock=RealTimeClock(),  # type: ignore[arg-type]
                         world=World(scenario.obstacles),
                         faults=make_channels(unplugs, seed) if unplugs else Channels())
        node = UltrasonicNode()
        record = ServedRun(scenario.name)
        self.served.append(record)
        self.serving.set()
        self.line.set_plugged(True)
        node.start(ctx)
        every = max(1, round(node.period / TICK_S))
        self.log(f"board: serving {scenario.name} (run {self.run_id})")
        last_sample = time.monotonic()
        try:
            while True:
                if _ended(events):
                    record.ended = "run ended"
                    break
                try:
                    _k, tick = ticks.get(timeout=0.2)
                except queue.Empty:
                    if time.monotonic() - last_sample > RUN_SILENT_S:
                        record.ended = f"no clock sample for {RUN_SILENT_S:.0f} s"
                        break
                    continue
                last_sample = time.monotonic()
                t = float(tick["t"])
                if t < record.last_t or round(t / TICK_S) % every:
                    continue
                was = self.line.master is not None
                node.step(t)
                record.last_t = t
                now = self.line.master is not None
                if was != now:
                    (record.plugged_at if now else record.unplugged_at).append(round(t, 3))
                    bus.put(SONAR_BOARD, {"t": round(t, 6),
                                          "event": "plugged" if now else "unplugged"})
                    self.log(f"board: t={t:.2f} s cable {'in' if now else 'out'}")
        finally:
            node.stop()
            figures = node.figures()
            record.bytes_written = figures["bytes_written"]
            record.dropped_bytes = figures["dropped_bytes"]
            record.scans = len(node.scan_sent_at)
            # The next run finds the board plugged in, as a bench's board normally is.
            self.line.set_plugged(True)
            self.serving.clear()
        self.log(f"board: {scenario.name} done ({record.ended}; {record.scans} scans, "
                 f"{record.bytes_written} bytes)")
        return record


def keep_plugged(follower: BoardFollower, done: threading.Event, every_s: float = 0.2) -> None:
    """Between runs, plug the line back in if QEMU closed it (a restarted QEMU listens on
    the same socket anew)."""
    while not done.wait(every_s):
        if not follower.serving.is_set():
            follower.line.set_plugged(True)


def _drain(q: queue.SimpleQueue) -> None:
    while not q.empty():
        q.get()


def _ended(events: queue.SimpleQueue) -> bool:
    while not events.empty():
        _k, e = events.get()
        if e.get("event") == "end":
            return True
    return False


def summary(follower: BoardFollower) -> Mapping[str, Any]:
    """What `hilbench board` writes to board.json."""
    line = follower.line
    return {"runs": [r.as_dict() for r in follower.served], "missed_runs": follower.missed,
            "line": {"path": str(line.path), "plugs": line.plugs, "unplugs": line.unplugs,
                     "hangups": line.hangups}}
