"""A run's bus.jsonl (the recorder's file): writing it, and reading it back into samples.

One JSON object per line, `{"key": ..., "p": payload}`, compact separators. The recorder
hands batches of samples (marshalled) down a pipe to a writer process running this file
as a script, `python -I -S bus_log.py PATH`, which turns them into lines and flushes every
batch; it imports nothing but the standard library, so it starts in milliseconds.
"""

from __future__ import annotations

import json
import marshal
import sys
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from json.encoder import c_make_encoder, encode_basestring_ascii
from pathlib import Path
from typing import Any, BinaryIO

BUS_LOG = "bus.jsonl"
#: Bytes of the length that precedes each marshalled batch on the writer's pipe.
BATCH_HEADER = 4

_COMPACT = json.JSONEncoder(separators=(",", ":"))


def payload_encoder() -> Callable[[Any], str]:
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


class LineFormatter:
    """Turns (key, payload) samples into bus.jsonl lines."""

    def __init__(self) -> None:
        self._encode = payload_encoder()
        # '{"key":"<key>","p":' of each key seen: a line is that, the payload and "}".
        self._heads: dict[str, str] = {}

    def lines(self, rows: Sequence[tuple[str, Any]]) -> str:
        """The lines of `rows`, each ending in a newline."""
        out: list[str] = []
        heads, encode = self._heads, self._encode
        for key, payload in rows:
            head = heads.get(key)
            if head is None:
                head = heads[key] = '{"key":' + encode_basestring_ascii(key) + ',"p":'
            out.append(head + encode(payload) + "}\n")
        return "".join(out)


def pack_batch(rows: list[tuple[str, Any]]) -> bytes:
    """One batch for the writer's pipe: its length, then `rows` marshalled.

    marshal (2.5x cheaper than pickle) takes the built-in types; what it refuses (an
    IntEnum, say) goes as its JSON read back, which the writer encodes to the same text.
    Anything with a buffer it turns into bytes (a numpy float64 would be), which JSON
    cannot encode: the writer then fails, and the recorder writes the file itself from
    the samples as they were.
    """
    try:
        blob = marshal.dumps(rows)
    except ValueError:
        blob = marshal.dumps([(k, json.loads(_COMPACT.encode(p))) for k, p in rows])
    return len(blob).to_bytes(BATCH_HEADER, "little") + blob


def write_batches(pipe: BinaryIO, path: Path) -> int:
    """The writer's loop: batches from `pipe` to lines in `path` until the pipe closes.

    Every batch is flushed to the OS as it arrives. A batch cut short (the bench died
    mid-write) is dropped. Returns the number of samples written.
    """
    formatter = LineFormatter()
    n = 0
    with open(path, "w", encoding="utf-8") as f:
        while len(header := pipe.read(BATCH_HEADER)) == BATCH_HEADER:
            size = int.from_bytes(header, "little")
            blob = pipe.read(size)
            if len(blob) != size:
                break
            rows = marshal.loads(blob)
            f.write(formatter.lines(rows))
            f.flush()
            n += len(rows)
    return n


def iter_samples(run_dir: Path) -> Iterator[tuple[str, dict[str, Any]]]:
    """Every (key, payload) of run_dir/bus.jsonl in recorded order.

    A torn last line (the run crashed mid-write) is skipped; any other bad line is an error
    naming the file and line, since it means the file is not a recorder's.
    """
    path = Path(run_dir) / BUS_LOG
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no bus recording (expected the recorder's {BUS_LOG})")
    with open(path, encoding="utf-8") as f:
        lines = f.readlines()
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            key, payload = row["key"], row["p"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            if n == len(lines) and not line.endswith("\n"):
                return
            raise ValueError(f"{path}:{n}: not a recorder line {{key, p}} ({exc})") from None
        yield str(key), payload


def load_series(run_dir: Path) -> dict[str, list[dict[str, Any]]]:
    """The run's samples grouped by key suffix, each list in recorded order."""
    series: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for key, payload in iter_samples(run_dir):
        series[key].append(payload)
    return dict(series)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -I -S bus_log.py PATH < batches (the recorder starts this)")
    import os
    import signal

    # Ctrl-C reaches the whole process group: keep writing until the bench closes the pipe.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Below the bench: woken by a batch, the writer should not preempt the stepping thread.
    os.nice(10)
    write_batches(sys.stdin.buffer, Path(sys.argv[1]))
