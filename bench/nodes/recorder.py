"""Recorder: every sample on the run's bus, in arrival order, into `bus.jsonl`.

One JSON object per line, `{"key": ..., "p": payload}`; lines are flushed every
step so a crash loses at most 10 ms of the record.
"""

from __future__ import annotations

import json
import queue
from collections import defaultdict
from collections.abc import Callable
from json.encoder import c_make_encoder, encode_basestring_ascii
from typing import Any

from bench.nodes.base import Node, RunContext

_COMPACT = json.JSONEncoder(separators=(",", ":"))


def _payload_encoder() -> Callable[[Any], str]:
    """json.dumps(p, separators=(",", ":")) of a payload, byte for byte, made cheaper.

    JSONEncoder.encode builds a new C encoder on every call (a third of the cost of a
    bus sample); this one is built once, with the same settings (ASCII, NaN allowed, keys
    in insertion order). It keeps no record of the containers it is inside: payloads are
    fresh trees of dicts, lists and scalars, never circular.
    """
    if c_make_encoder is None:  # an interpreter without the C accelerator
        return _COMPACT.encode
    encode = c_make_encoder(None, _COMPACT.default, encode_basestring_ascii, None, ":", ",",
                            False, False, True)
    return lambda payload: "".join(encode(payload, 0))


class RecorderNode(Node):
    name = "recorder"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.samples = ctx.bus.queue("**")
        self.file = open(ctx.run_dir / "bus.jsonl", "w", encoding="utf-8")  # noqa: SIM115
        self.series: dict[str, list[dict[str, Any]]] = defaultdict(list)
        self._encode = _payload_encoder()
        # '{"key":"<key>","p":' of each key seen: the line is that, the payload and "}".
        self._heads: dict[str, str] = {}

    def step(self, t: float) -> None:
        out: list[str] = []
        get, series, encode, heads = self.samples.get_nowait, self.series, self._encode, self._heads
        while True:
            try:
                key, payload = get()
            except queue.Empty:
                break
            series[key].append(payload)
            head = heads.get(key)
            if head is None:
                head = heads[key] = '{"key":' + encode_basestring_ascii(key) + ',"p":'
            out.append(head + encode(payload) + "}\n")
        if out:
            self.file.write("".join(out))
            self.file.flush()

    def stop(self) -> None:
        f = getattr(self, "file", None)
        if f is not None and not f.closed:
            self.step(0.0)
            f.close()
