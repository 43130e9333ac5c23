"""The run's Zenoh bus: session set-up and the key schema (docs/contracts/zenoh-keys.md).

Every edge of the data flow is a key under one prefix per run,
`hil/<run_id>/...`, so several runs can share a network without seeing each
other. Payloads are UTF-8 JSON objects carrying at least `t`, the run's sim
time in seconds, so any Zenoh client can watch a run.
"""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import zenoh

KEY_ROOT = "hil"

# Key suffixes under the run prefix; docs/contracts/zenoh-keys.md documents each.
CLOCK = "clock"
DRIVER_DEMAND = "driver/demand"
PLANT_CMD = "plant/cmd"
PLANT_STATE = "plant/state"
SONAR_SCAN = "sonar/scan"
WORLD_CONTACT = "world/contact"
CAN_FRAME = "can/{name}"
DUT_EVENT = "dut/event"
RUN_EVENT = "run/event"


def run_prefix(run_id: str) -> str:
    """The key prefix of one run."""
    return f"{KEY_ROOT}/{run_id}"


def zenoh_config(
    listen: Iterable[str] = (), connect: Iterable[str] = (), mode: str = "peer"
) -> zenoh.Config:
    """A Zenoh config for a run: peer mode, no multicast scouting, explicit endpoints only.

    With no endpoints the session is private to this process, which is what a
    single-process run wants; `listen`/`connect` open it to other processes.
    """
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "true" if connect and mode == "peer" else "false")
    # Samples are small JSON; shared memory buys nothing and each session left a
    # /dev/shm segment open in the process (one descriptor per run, `hilbench perf soak`).
    conf.insert_json5("transport/shared_memory/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return conf


@dataclass
class Latest:
    """The most recent sample of a key, handed over from Zenoh's callback thread."""

    value: dict[str, Any] | None = None
    count: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def set(self, value: dict[str, Any]) -> None:
        with self._lock:
            self.value = value
            self.count += 1

    def get(self) -> dict[str, Any] | None:
        with self._lock:
            return self.value


class RunBus:
    """One run's view of a Zenoh session: publishers and subscribers under its prefix.

    Callbacks only hand samples to a queue or a `Latest` slot; nodes read them
    in their own step, on the runner's clock.
    """

    def __init__(self, session: zenoh.Session, prefix: str) -> None:
        self.session = session
        self.prefix = prefix
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._subscribers: list[zenoh.Subscriber] = []

    def key(self, suffix: str) -> str:
        return f"{self.prefix}/{suffix}"

    def put(self, suffix: str, payload: dict[str, Any]) -> None:
        """Publish `payload` as JSON on `<prefix>/<suffix>`."""
        pub = self._publishers.get(suffix)
        if pub is None:
            pub = self.session.declare_publisher(
                self.key(suffix), encoding=zenoh.Encoding.APPLICATION_JSON
            )
            self._publishers[suffix] = pub
        pub.put(json.dumps(payload, separators=(",", ":")))

    def subscribe(self, suffix: str, handler: Callable[[str, dict[str, Any]], None]) -> None:
        """Call `handler(key_suffix, payload)` for each sample on `<prefix>/<suffix>`."""
        cut = len(self.prefix) + 1

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                payload = json.loads(sample.payload.to_bytes())
            except ValueError:
                return  # not ours: another tool publishing junk must not kill the run
            handler(str(sample.key_expr)[cut:], payload)

        self._subscribers.append(self.session.declare_subscriber(self.key(suffix), on_sample))

    def latest(self, suffix: str) -> Latest:
        """A slot that always holds the newest sample of `<prefix>/<suffix>`."""
        slot = Latest()
        self.subscribe(suffix, lambda _k, p: slot.set(p))
        return slot

    def queue(self, suffix: str) -> queue.SimpleQueue[tuple[str, dict[str, Any]]]:
        """A queue receiving every sample of `<prefix>/<suffix>` (wildcards allowed)."""
        q: queue.SimpleQueue[tuple[str, dict[str, Any]]] = queue.SimpleQueue()
        self.subscribe(suffix, lambda k, p: q.put((k, p)))
        return q

    def close(self) -> None:
        """Undeclare everything this bus declared; the session stays open."""
        for sub in self._subscribers:
            sub.undeclare()
        for pub in self._publishers.values():
            pub.undeclare()
        self._subscribers.clear()
        self._publishers.clear()
