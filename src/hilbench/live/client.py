"""A Foxglove WebSocket client: what the tests and `hilbench perf live` watch a run with.

A real client over a real socket (the `websockets` package), speaking the subprotocol the
SDK's server offers (``foxglove.sdk.v1``; it refuses ``foxglove.websocket.v1`` with HTTP
400). It reads the server info and the advertised channels, subscribes, and decodes every
message with the schema its channel advertised: protobuf through the FileDescriptorSet the
server sends (Foxglove's own schemas), JSON as JSON.

    python -m hilbench.live.client ws://127.0.0.1:8765 --seconds 30

prints, as one JSON object, what it received per topic and how fast.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import json
import struct
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

SUBPROTOCOL = "foxglove.sdk.v1"
#: Binary opcodes from the server.
OP_MESSAGE_DATA = 0x01
OP_TIME = 0x02


@dataclass
class Channel:
    """One advertised channel, with its decoder."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    decode: Any = None


@dataclass
class Received:
    """One decoded message."""

    topic: str
    schema_name: str
    log_time_ns: int
    message: Any  # a protobuf message or a JSON value


def protobuf_decoder(schema_name: str, schema_b64: str) -> Any:
    """A function bytes -> message for a protobuf channel, from its FileDescriptorSet."""
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for fd in files.file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))
    return cls.FromString


def _decoder(ch: dict[str, Any]) -> Any:
    if ch["encoding"] == "protobuf":
        return protobuf_decoder(ch["schemaName"], ch["schema"])
    if ch["encoding"] == "json":
        return json.loads
    return bytes


@dataclass
class LiveClient:
    """Connects to `url`, subscribes to `topics` (None: every channel, also those advertised
    later) and decodes what comes until `stop` is set, `seconds` pass or the server goes."""

    url: str
    topics: set[str] | None = None
    keep: bool = True  # keep every decoded message (tests); False: only count (benchmarks)
    stop: threading.Event = field(default_factory=threading.Event)
    seconds: float | None = None
    connect_timeout_s: float = 30.0
    server_info: dict[str, Any] | None = None
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Received] = field(default_factory=list)
    counts: Counter[str] = field(default_factory=Counter)
    bytes: int = 0
    times_ns: list[int] = field(default_factory=list)
    first_wall: float | None = None
    last_wall: float | None = None
    subprotocol: str | None = None
    connected: threading.Event = field(default_factory=threading.Event)
    error: str | None = None

    def run(self) -> LiveClient:
        """Watch until done (blocking); returns self."""
        asyncio.run(self._main())
        return self

    def start(self) -> threading.Thread:
        """Watch in a thread of its own; set `stop` to end it."""
        thread = threading.Thread(target=self.run, name="live-client", daemon=True)
        thread.start()
        return thread

    async def _connect(self) -> Any:
        deadline = time.monotonic() + self.connect_timeout_s
        while True:
            try:
                return await websockets.connect(self.url, subprotocols=[SUBPROTOCOL],
                                                max_size=None, max_queue=None, open_timeout=5,
                                                close_timeout=1)
            except (TimeoutError, OSError, websockets.InvalidHandshake):
                if time.monotonic() > deadline or self.stop.is_set():
                    raise
                await asyncio.sleep(0.05)

    async def _main(self) -> None:
        try:
            ws = await self._connect()
        except Exception as exc:
            self.error = f"cannot connect to {self.url}: {exc}"
            return
        self.subprotocol = ws.subprotocol
        self.connected.set()
        end = None if self.seconds is None else time.monotonic() + self.seconds
        subs: dict[int, Channel] = {}
        next_sub = 1
        try:
            while not self.stop.is_set() and (end is None or time.monotonic() < end):
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout=0.1)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    op = msg.get("op")
                    if op == "serverInfo":
                        self.server_info = msg
                    elif op == "advertise":
                        wanted = []
                        for ch in msg["channels"]:
                            c = Channel(ch["id"], ch["topic"], ch["encoding"], ch["schemaName"],
                                        ch.get("schemaEncoding", ""), _decoder(ch))
                            self.channels[c.id] = c
                            if self.topics is None or c.topic in self.topics:
                                subs[next_sub] = c
                                wanted.append({"id": next_sub, "channelId": c.id})
                                next_sub += 1
                        if wanted:
                            await ws.send(json.dumps({"op": "subscribe",
                                                      "subscriptions": wanted}))
                    elif op == "unadvertise":
                        gone = set(msg.get("channelIds", ()))
                        for sid in [s for s, c in subs.items() if c.id in gone]:
                            del subs[sid]
                    continue
                now = time.monotonic()
                if frame[0] == OP_TIME:
                    self.times_ns.append(struct.unpack_from("<Q", frame, 1)[0])
                elif frame[0] == OP_MESSAGE_DATA:
                    sid, log_time = struct.unpack_from("<IQ", frame, 1)
                    c = subs.get(sid)
                    if c is None:
                        continue
                    self.first_wall = self.first_wall or now
                    self.last_wall = now
                    self.counts[c.topic] += 1
                    self.bytes += len(frame)
                    if self.keep:
                        self.messages.append(Received(c.topic, c.schema_name, log_time,
                                                      c.decode(frame[13:])))
        except websockets.ConnectionClosed:
            pass
        finally:
            await ws.close()

    def of(self, topic: str) -> list[Received]:
        """The decoded messages of one topic, in arrival order."""
        return [m for m in self.messages if m.topic == topic]

    def summary(self) -> dict[str, Any]:
        """What was received, per topic, and the delivery rate while messages came."""
        span = (self.last_wall - self.first_wall) if self.first_wall and self.last_wall else 0.0
        total = sum(self.counts.values())
        return {"subprotocol": self.subprotocol, "channels": len(self.channels),
                "messages": total, "bytes": self.bytes, "seconds": round(span, 3),
                "messages_per_s": round(total / span, 1) if span > 0 else 0.0,
                "time_broadcasts": len(self.times_ns), "per_topic": dict(self.counts),
                "error": self.error}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hilbench.live.client",
                                description="watch a live hilbench run; print what came")
    p.add_argument("url", help="e.g. ws://127.0.0.1:8765")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long")
    p.add_argument("--topic", action="append", default=None, help="only these (default: all)")
    args = p.parse_args(argv)
    client = LiveClient(args.url, topics=set(args.topic) if args.topic else None, keep=False,
                        seconds=args.seconds)
    with contextlib.suppress(KeyboardInterrupt):
        client.run()
    print(json.dumps(client.summary()), flush=True)
    return 1 if client.error else 0


if __name__ == "__main__":
    sys.exit(main())
