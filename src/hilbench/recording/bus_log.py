"""A run's bus.jsonl (the recorder's file): writing it, and reading it back into samples.

One JSON object per line, `{"key": ..., "p": payload}`, compact, UTF-8. Payloads are
encoded with orjson (~0.6 us a sample, 5x less than the standard library's json), so the
recorder can write every batch from the stepping thread without a helper process. orjson
writes floats in their shortest form (`4.29e-5`) and non-finite floats as `null` (JSON
has no NaN); a payload it refuses (an int beyond 64 bits, a key that is not a string)
goes through the standard library's compact encoder instead, so nothing is dropped.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections import defaultdict
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import orjson

BUS_LOG = "bus.jsonl"

_COMPACT = json.JSONEncoder(separators=(",", ":"), ensure_ascii=False)
#: numpy scalars and arrays are written as numbers and lists, not refused.
_ORJSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY


def _fallback(payload: Any) -> bytes:
    """What orjson refuses, through the standard library, with non-finite floats as null
    as orjson writes them (so a NaN reads back the same whichever encoder wrote it)."""
    return _COMPACT.encode(_finite(payload)).encode()


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


class LineEncoder:
    """Turns (key, payload) samples into bus.jsonl lines (bytes)."""

    def __init__(self) -> None:
        # b'{"key":"<key>","p":' of each key seen: a line is that, the payload and b"}\n".
        self._heads: dict[str, bytes] = {}

    def lines(self, rows: Sequence[tuple[str, Any]]) -> bytes:
        """The lines of `rows`, each ending in a newline."""
        heads = self._heads
        dumps, options = orjson.dumps, _ORJSON_OPTIONS
        out: list[bytes] = []
        for key, payload in rows:
            head = heads.get(key)
            if head is None:
                head = heads[key] = b'{"key":' + orjson.dumps(key) + b',"p":'
            try:
                body = dumps(payload, option=options)
            except TypeError:  # orjson.JSONEncodeError: a big int, a non-string key, ...
                body = _fallback(payload)
            out.append(head + body + b"}\n")
        return b"".join(out)


class BusLogWriter:
    """Appends batches of samples to a bus.jsonl as they come, one write() per batch.

    Each batch is in the kernel once write() returns, so a bench that dies loses only the
    samples it had not handed over yet.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._encoder = LineEncoder()
        self._fd: int | None = os.open(
            path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND | os.O_CLOEXEC, 0o644)

    def write(self, rows: Sequence[tuple[str, Any]]) -> None:
        """Append `rows`; OSError (naming the file) if the disk refuses them."""
        if self._fd is None:
            raise ValueError(f"{self.path}: the bus log is closed")
        view = memoryview(self._encoder.lines(rows))
        try:
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as exc:
            raise OSError(exc.errno, f"{self.path}: cannot write the bus recording "
                                     f"({exc.strerror}); free some space or pick another "
                                     "--out directory") from exc

    def close(self) -> None:
        """Close the file (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)


def iter_samples(run_dir: Path, keys: Collection[str] | None = None
                 ) -> Iterator[tuple[str, dict[str, Any]]]:
    """Every (key, payload) of run_dir/bus.jsonl in recorded order; with `keys`, only the
    samples of those keys.

    A torn last line (the run crashed mid-write) is skipped; any other bad line is an error
    naming the file and line, since it means the file is not a recorder's. With `keys`, a
    line the recorder wrote under another key is skipped unparsed (most of a recording is
    samples a reader does not want, and parsing them was most of its time), so only the
    lines that are read are checked.
    """
    path, lines = _read_lines(run_dir)
    if keys is None:
        yield from _parse(path, lines, range(len(lines)))
    else:
        yield from _samples_of(path, lines, frozenset(keys))


def _read_lines(run_dir: Path) -> tuple[Path, list[str]]:
    path = Path(run_dir) / BUS_LOG
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no bus recording (expected the recorder's {BUS_LOG})")
    with open(path, encoding="utf-8") as f:
        return path, f.readlines()


def _other_keys_line(wanted: frozenset[str]) -> Callable[[str], Any]:
    """A test of a line: true if it is in LineEncoder's form, {"key":"<key>","p":..., with a
    key (read without parsing the line) not in `wanted`. A key with a backslash has escapes,
    so its text is not the key: that line, as every line in another form, is not matched (it
    is parsed)."""
    keys = "|".join(re.escape(k) for k in sorted(wanted))
    return re.compile(r'\{"key":"(?!(?:' + keys + r')")[^"\\]*","p":').match


def _samples_of(path: Path, lines: list[str], wanted: frozenset[str]
                ) -> list[tuple[str, Any]]:
    """The (key, payload) samples of `wanted` keys in `lines`, the other keys' lines in
    LineEncoder's form skipped unparsed."""
    skipped = _other_keys_line(wanted)
    try:  # every line at once; if one needs more care, line by line below
        loads = orjson.loads
        rows = [loads(line) for line in lines if not skipped(line)]
        samples = [(row["key"], row["p"]) for row in rows]
        if all(type(key) is str and key in wanted for key, _ in samples):
            return samples
    except (ValueError, KeyError, TypeError):
        pass
    picked = [i for i, line in enumerate(lines) if not skipped(line)]
    return [(key, p) for key, p in _parse(path, lines, picked) if key in wanted]


def _parse(path: Path, lines: list[str], indices: Iterable[int]
           ) -> Iterator[tuple[str, dict[str, Any]]]:
    """(key, payload) of lines[i] for each of `indices`, in order: a blank line skipped, a
    torn last line skipped, any other bad line a ValueError naming the file and line."""
    for i in indices:
        line = lines[i]
        if not line.strip():
            continue
        try:
            row = _load_line(line)
            key, payload = row["key"], row["p"]
        except (ValueError, KeyError, TypeError) as exc:
            if i == len(lines) - 1 and not line.endswith("\n"):
                return
            raise ValueError(f"{path}:{i + 1}: not a recorder line {{key, p}} ({exc})"
                             ) from None
        yield str(key), payload


def _load_line(line: str) -> Any:
    try:
        return orjson.loads(line)
    except orjson.JSONDecodeError:
        return json.loads(line)  # older recordings wrote NaN and Infinity, which orjson refuses


def load_series(run_dir: Path, keys: Collection[str] | None = None
                ) -> dict[str, list[dict[str, Any]]]:
    """The run's samples grouped by key suffix, each list in recorded order; with `keys`,
    only those keys' (the other lines are skipped unparsed, see iter_samples)."""
    series: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for key, payload in iter_samples(run_dir, keys):
        series[key].append(payload)
    return dict(series)
