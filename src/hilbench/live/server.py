"""The live view: a Foxglove WebSocket server fed from a run's recorded samples.

Who does what:

* the SDK's server (its own threads, in Rust) speaks the WebSocket protocol;
* its callbacks (a client subscribes or unsubscribes) only put a note on a queue;
* the runner's stepping thread does nothing for the view but what ``LiveNode`` does (a
  snapshot of the world's obstacles, only while a client watches); the samples are the
  recorder's own list, which the stepping thread fills anyway;
* one converter thread (``hilbench-live``) reads that list behind the run, turns samples
  into Foxglove messages and logs them. It sleeps on the queue while nobody is subscribed,
  so without a client the live view costs the run nothing but its start.

Nothing here writes to the bus or to the run's files, so recordings are the same with and
without a client (and, in lockstep, byte for byte the same as without ``--live``).
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import foxglove
import orjson
from foxglove.channels import (
    FrameTransformChannel,
    LaserScanChannel,
    LogChannel,
    PosesInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import Log, LogLevel
from foxglove.websocket import Capability

from hilbench import bus as keys
from hilbench.errors import BadInput
from hilbench.live import DEFAULT_PORT, scene
from hilbench.live import topics as tp
from hilbench.recording.mcap_export import schema_for
from hilbench.world.ring import SensorSpec

LOOPBACK = "127.0.0.1"
#: The converter publishes the drawn topics at most this often (wall seconds): a display
#: needs no more, and in an unpaced lockstep run samples come ~65x faster than real time.
FRAME_S = 0.02
#: The trail (a growing list of poses) is re-sent at most this often (wall seconds).
TRAIL_PERIOD_S = 0.25
#: A trail point every this much sim time, at most TRAIL_MAX_POINTS of them (then halved).
TRAIL_STEP_S = 0.1
TRAIL_MAX_POINTS = 4000
#: When the converter is further behind than this many samples (an unpaced lockstep run
#: outpacing it), the older ones only update the drawn state: the raw channels resume
#: from the newest, so the view stays current instead of drifting behind.
MAX_LAG_ROWS = 4000
#: At a run's end the converter gets this long (wall seconds) to publish what is left.
END_FLUSH_S = 2.0
#: How long a server with subscribers stays up after its last message (wall seconds).
STOP_GRACE_S = 0.5
#: The drawn state is re-sent this often (wall seconds) for panels that came in late.
RESEND_S = 2.0
LOG_NAME = "hilbench"

log = logging.getLogger(__name__)


def live_host(zenoh_listen: Sequence[str] = ()) -> str:
    """Loopback, unless a `--zenoh-listen` endpoint opens the run beyond this machine: then
    the live view is offered on that endpoint's address too."""
    for endpoint in zenoh_listen:
        _proto, _, address = endpoint.partition("/")
        host = address.rsplit(":", 1)[0].strip("[]")
        if host and host not in ("127.0.0.1", "localhost", "::1") and not host.startswith("127."):
            return host
    return LOOPBACK


@dataclass
class RunFeed:
    """One run as the live view follows it: the recorder's samples, the world's obstacles."""

    run_id: str
    scenario: str
    seed: int
    chair_length: float
    chair_width: float
    ring: list[SensorSpec]
    rows: list[tuple[str, Any]]  # the recorder's list: (key, payload), in bus order
    #: (sim t, obstacles) snapshots from the stepping thread, only while someone watches.
    obstacles: list[tuple[float, tuple[Any, ...]]] = field(default_factory=list)
    #: Read by LiveNode: the stepping thread snapshots the world only while this is true.
    watching: bool = False
    #: LiveNode sets it to None to have the current world sent again (a new subscriber).
    last_obstacles: tuple[Any, ...] | None = None
    ended: bool = False


class _Listener:
    """The SDK's server callbacks: each only puts a note on the converter's queue."""

    def __init__(self, notes: queue.SimpleQueue[tuple[Any, ...]]) -> None:
        self._notes = notes

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._notes.put(("subscribe", channel.topic))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._notes.put(("unsubscribe", channel.topic))


class LiveServer:
    """A Foxglove WebSocket server for one `hilbench run` or `replay` (all of its runs).

    Time on every message and in the server's time broadcast is the run's sim time, so
    Foxglove's timeline follows virtual time in lockstep. Each new run clears the scene.
    """

    def __init__(self, port: int = DEFAULT_PORT, host: str = LOOPBACK,
                 name: str = "hilbench") -> None:
        self._notes: queue.SimpleQueue[tuple[Any, ...]] = queue.SimpleQueue()
        self._context = ctx = foxglove.Context()
        # Every channel before the server: a client that connects at once gets them all in
        # its first advertisement (one made while it subscribes can be refused as unknown).
        self.scene = SceneUpdateChannel(tp.SCENE, context=ctx)
        self.transforms = FrameTransformChannel(tp.TRANSFORMS, context=ctx)
        self.trail = PosesInFrameChannel(tp.TRAIL, context=ctx)
        self.sonar = LaserScanChannel(tp.SONAR, context=ctx)
        self.events = LogChannel(tp.EVENTS, context=ctx)
        self.verdicts = foxglove.Channel(tp.VERDICTS, schema=tp.VERDICTS_SCHEMA, context=ctx)
        self._raw: dict[str, foxglove.Channel] = {
            key: foxglove.Channel(tp.bus_topic(key), schema=schema, context=ctx)
            for key, schema in tp.contract_schemas().items()}
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, capabilities=[Capability.Time],
                server_listener=_Listener(self._notes), context=ctx)
        except Exception as exc:  # the SDK raises its own error types for bind failures
            raise BadInput(f"--live {port}: cannot serve on {host}:{port} ({exc}); pick "
                           "another port with --live PORT (0: any free port)") from None
        self.host = host
        self.port = self.server.port
        self._view = _View(self)
        self.delivered = 0  # messages logged while someone was subscribed
        self.converter_cpu_s = 0.0  # CPU seconds the converter thread has used so far
        self._thread = threading.Thread(target=self._run, name="hilbench-live", daemon=True)
        self._thread.start()

    def channel_count(self) -> int:
        """How many channels the server advertises now."""
        return 6 + len(self._raw)  # scene, transforms, trail, sonar, events, verdicts + raw

    def subscribed_topics(self) -> set[str]:
        """The topics some client is subscribed to, as the converter thread has heard."""
        return {topic for topic, n in list(self._view.subscriptions.items()) if n}

    @property
    def url(self) -> str:
        """Where Foxglove connects (Open connection -> Foxglove WebSocket)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    # ---- called by the runner (any thread); each only queues a note ----

    def begin_run(self, feed: RunFeed) -> None:
        """Follow a new run (its samples come from `feed.rows` as the recorder gets them)."""
        self._notes.put(("run", feed))

    def end_run(self, feed: RunFeed, verdicts: list[dict[str, Any]], passed: bool,
                t_end: float) -> None:
        """The run is over and judged: publish what is left of it, then its verdicts."""
        feed.ended = True
        self._notes.put(("verdicts", feed, verdicts, passed, t_end))

    def close(self) -> None:
        """Publish what is queued (up to END_FLUSH_S), then stop the thread and the server."""
        self._notes.put(("stop",))
        self._thread.join(timeout=END_FLUSH_S + 5.0)
        if self._view.watching:
            # The SDK's server drops what its clients' queues still hold when it stops (the
            # last run's verdicts, logged a moment ago): give them time to go out.
            time.sleep(STOP_GRACE_S)
        with contextlib.suppress(Exception):
            self.server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- the converter thread ----

    def raw_channel(self, key: str, payload: Any) -> foxglove.Channel:
        """The JSON channel of a bus key, made when a key outside the contract first shows."""
        ch = self._raw.get(key)
        if ch is None:
            ch = self._raw[key] = foxglove.Channel(tp.bus_topic(key),
                                                   schema=schema_for([payload]),
                                                   context=self._context)
        return ch

    def _run(self) -> None:
        view = self._view
        while True:
            timeout = FRAME_S if view.watching else 0.5
            try:
                note = self._notes.get(timeout=timeout)
            except queue.Empty:
                note = None
            try:
                if note is not None and not self._handle(note):
                    return
                while True:  # everything else that is waiting, then one frame
                    try:
                        more = self._notes.get_nowait()
                    except queue.Empty:
                        break
                    if not self._handle(more):
                        return
                view.frame()
            except Exception:  # the view must never take the run down with it
                log.exception("live view: a frame failed; carrying on")
            self.converter_cpu_s = time.thread_time()

    def _handle(self, note: tuple[Any, ...]) -> bool:
        view = self._view
        kind = note[0]
        if kind == "subscribe":
            view.subscribed(note[1], +1)
        elif kind == "unsubscribe":
            view.subscribed(note[1], -1)
        elif kind == "run":
            view.follow(note[1])
        elif kind == "verdicts":
            view.finish(*note[1:])
        elif kind == "stop":
            view.drain(time.monotonic() + END_FLUSH_S)
            return False
        return True


class _View:
    """What the converter thread knows of the current run, and how it publishes it."""

    def __init__(self, server: LiveServer) -> None:
        self.server = server
        self.subscriptions: dict[str, int] = {}
        self.watching = False
        self.feed: RunFeed | None = None
        self.cursor = 0
        self._reset_state()

    def _reset_state(self) -> None:
        self.t = 0.0
        self.state: dict[str, Any] | None = None
        self.sonar: dict[str, Any] | None = None
        self.contact: dict[str, Any] | None = None
        self.status: tuple[Any, ...] | None = None
        self.trail: list[tuple[float, float, float]] = []
        self.trail_t = -math.inf
        self.obstacles: tuple[Any, ...] = ()
        self.shown_obstacles = 0
        self.nearest: int | None = None
        self.dirty: set[str] = set()
        self.sent_trail = -math.inf
        self.sent_statics = -math.inf
        self.trail_len_sent = 0

    # ---- notes ----

    def subscribed(self, topic: str, delta: int) -> None:
        self.subscriptions[topic] = max(0, self.subscriptions.get(topic, 0) + delta)
        watching = any(self.subscriptions.values())
        if watching and not self.watching:
            self._catch_up()
        self.watching = watching
        if self.feed is not None:
            self.feed.watching = watching
            if watching and delta > 0:
                self.feed.last_obstacles = None  # the node sends the world again
        if delta > 0:
            self.sent_statics = -math.inf  # a new panel gets the whole scene at once

    def follow(self, feed: RunFeed) -> None:
        if self.feed is not None and not self.feed.ended:
            self.feed.watching = False
        if self.feed is not None:
            self.server.server.clear_session()  # clients drop the last run's messages
        self.feed = feed
        self.cursor = 0
        self._reset_state()
        feed.watching = self.watching
        self._log(0.0, f"run {feed.run_id}: {feed.scenario} (seed {feed.seed}) started")
        if self.watching and self.server.scene.has_sinks():
            self.server.scene.log(scene.clear_scene(0.0), log_time=0)
            self.server.delivered += 1

    def finish(self, feed: RunFeed, verdicts: list[dict[str, Any]], passed: bool,
               t_end: float) -> None:
        if feed is self.feed:
            self.drain(time.monotonic() + END_FLUSH_S)
        payload = {"t": t_end, "run_id": feed.run_id, "scenario": feed.scenario,
                   "seed": feed.seed, "passed": passed, "verdicts": verdicts}
        if self.server.verdicts.has_sinks():
            self.server.verdicts.log(orjson.dumps(payload), log_time=scene.sim_ns(t_end))
            self.server.delivered += 1
        for v in verdicts:
            self._log(t_end, f"verdict {v['name']}: {'PASS' if v['passed'] else 'FAIL'} "
                             f"{v.get('detail', '')}",
                      LogLevel.Info if v["passed"] else LogLevel.Error)
        self._log(t_end, f"run {feed.run_id}: {'PASSED' if passed else 'FAILED'}",
                  LogLevel.Info if passed else LogLevel.Error)

    # ---- frames ----

    def drain(self, deadline: float) -> None:
        """Publish what is left of the current run (until `deadline`, wall time)."""
        while self.feed is not None and self.watching and time.monotonic() < deadline:
            if not self.frame():
                break

    def frame(self) -> bool:
        """Take the samples the run made since the last frame and publish them; True if any."""
        feed = self.feed
        if feed is None or not self.watching:
            return False
        rows = feed.rows
        end = len(rows)  # appends meanwhile wait for the next frame
        start = self.cursor
        if end - start > MAX_LAG_ROWS:
            self._absorb(rows, start, end - MAX_LAG_ROWS)
            start = end - MAX_LAG_ROWS
        self.cursor = end
        if start < end:
            self._stream(rows, start, end)
        self._publish()
        return start < end

    def _catch_up(self) -> None:
        """A first subscriber: what was missed only updates the drawn state."""
        if self.feed is not None:
            end = len(self.feed.rows)
            self._absorb(self.feed.rows, self.cursor, end)
            self.cursor = end

    def _absorb(self, rows: list[tuple[str, Any]], start: int, end: int) -> None:
        note = self._note
        for i in range(start, end):
            key, p = rows[i]
            note(key, p, False)

    def _stream(self, rows: list[tuple[str, Any]], start: int, end: int) -> None:
        server, note = self.server, self._note
        dumps, option = orjson.dumps, orjson.OPT_SERIALIZE_NUMPY
        raw = server._raw
        # key -> the channel's log (its Rust side: the Python wrapper's checks cost as much
        # again), or None when nobody is subscribed to it; asked once a frame.
        logs: dict[str, Any] = {}
        sent = 0
        for i in range(start, end):
            key, p = rows[i]
            note(key, p, True)
            log_raw = logs.get(key, False)
            if log_raw is False:
                ch = raw.get(key) or server.raw_channel(key, p)
                log_raw = logs[key] = ch.base.log if ch.has_sinks() else None
            if log_raw is not None:
                t = p.get("t") if isinstance(p, dict) else None
                ns = round(t * 1e9) if isinstance(t, int | float) else round(self.t * 1e9)
                log_raw(dumps(p, option=option), ns if ns > 0 else 0, None)
                sent += 1
        server.delivered += sent

    def _note(self, key: str, p: dict[str, Any], live: bool) -> None:
        """Update the drawn state with one sample (and log its events when `live`)."""
        if key == keys.CLOCK:
            self.t = p["t"]
        elif key == keys.PLANT_STATE:
            self.state = p
            self.dirty.add("tf")
            if p["t"] - self.trail_t >= TRAIL_STEP_S:
                self.trail_t = p["t"]
                self.trail.append((p["x"], p["y"], p["heading"]))
                if len(self.trail) > TRAIL_MAX_POINTS:
                    self.trail = self.trail[::2]
        elif key == keys.SONAR_SCAN:
            self.sonar = p
            self.dirty.add("sonar")
        elif key == keys.WORLD_CONTACT:
            self.contact = p
            self.dirty.add("nearest")
            if p.get("obstacle") != self.nearest:
                self.nearest = p.get("obstacle")
                self.dirty.add("obstacles")
        elif key == "can/CONTROLLER_STATUS":
            signals = p.get("signals") or {}
            status = tuple(v for k, v in sorted(signals.items()) if not k.startswith("nearest"))
            if status != self.status:
                if live and self.status is not None:
                    flags = ", ".join(f"{k}={v:g}" for k, v in sorted(signals.items())
                                      if not k.startswith("nearest"))
                    self._log(p["t"], f"DUT status: {flags}")
                self.status = status
        elif not live:
            return
        elif key == tp.FAULT_EVENT:
            self._fault_log(p)
        elif key == keys.DUT_EVENT:
            self._log(p["t"], f"DUT {p.get('event')}: {p.get('description', '')} "
                              f"(return code {p.get('returncode')})", LogLevel.Warning)
        elif key == keys.RUN_EVENT:
            self._log(p["t"], f"run {p.get('event')}")

    def _fault_log(self, p: dict[str, Any]) -> None:
        event = p.get("event")
        if event in ("on", "off"):
            self._log(p["t"], f"fault {p.get('kind')}:{p.get('target')} "
                              f"{'starts' if event == 'on' else 'ends'}",
                      LogLevel.Warning if event == "on" else LogLevel.Info)
        elif event == "placed":
            self._log(p["t"], f"fault {p.get('kind')} placed obstacle {p.get('obstacle')} at "
                              f"({p.get('x')}, {p.get('y')})", LogLevel.Warning)

    def _log(self, t: float, message: str, level: LogLevel = LogLevel.Info) -> None:
        events = self.server.events
        if events.has_sinks():
            events.log(Log(timestamp=scene.timestamp(t), level=level, message=message,
                           name=LOG_NAME), log_time=scene.sim_ns(t))
            self.server.delivered += 1

    def _publish(self) -> None:
        """The drawn topics, from the newest state (each only if someone subscribed)."""
        server, feed = self.server, self.feed
        assert feed is not None
        now = time.monotonic()
        snapshots = feed.obstacles
        taken = len(snapshots)
        if taken:
            _t, snapshot = snapshots[taken - 1]
            del snapshots[:taken]  # not clear(): one the node appended meanwhile stays
            if snapshot != self.obstacles:
                self.obstacles = snapshot
                self.dirty.add("obstacles")
        statics = now - self.sent_statics >= RESEND_S
        if statics:
            self.sent_statics = now
            self.dirty.update(("obstacles", "sonar", "nearest", "tf", "chair"))
        t = self.state["t"] if self.state is not None else self.t
        ns = scene.sim_ns(t)
        sent = 0
        if self.dirty and server.scene.has_sinks():
            entities = []
            if "chair" in self.dirty:
                entities.append(scene.chair_entity(feed.chair_length, feed.chair_width, t))
            if self.sonar is not None and "sonar" in self.dirty:
                entities.append(scene.sonar_entity(feed.ring, self.sonar["d"], self.sonar["t"]))
            if self.contact is not None and "nearest" in self.dirty:
                entities.append(scene.nearest_entity(self.contact))
            deletions = []
            if "obstacles" in self.dirty:
                entities += scene.obstacle_entities(self.obstacles, t, self.nearest)
                deletions = scene.obstacle_deletions(len(self.obstacles),
                                                     self.shown_obstacles, t)
                self.shown_obstacles = len(self.obstacles)
            if entities or deletions:
                server.scene.log(scene.scene(entities, deletions), log_time=ns)
                sent += 1
        if self.state is not None and "tf" in self.dirty and server.transforms.has_sinks():
            server.transforms.log(scene.chair_transform(self.state),
                                  log_time=scene.sim_ns(self.state["t"]))
            sent += 1
        if self.sonar is not None and "sonar" in self.dirty and server.sonar.has_sinks():
            server.sonar.log(scene.sonar_scan(feed.ring, self.sonar["d"], self.sonar["t"]),
                             log_time=scene.sim_ns(self.sonar["t"]))
            sent += 1
        if self.trail and (statics or (len(self.trail) != self.trail_len_sent
                                       and now - self.sent_trail >= TRAIL_PERIOD_S)) \
                and server.trail.has_sinks():
            self.sent_trail, self.trail_len_sent = now, len(self.trail)
            server.trail.log(scene.trail(self.trail, t), log_time=ns)
            sent += 1
        self.dirty.clear()
        server.server.broadcast_time(scene.sim_ns(self.t))
        server.delivered += sent


