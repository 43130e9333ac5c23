"""All bus samples of a run as MCAP, one JSON channel per key, for Foxglove.

Each channel carries a JSON Schema inferred from its samples, so Foxglove's plot and
raw-message panels know the fields. Log times are the run's sim time (the payload's
`t`), in nanoseconds, so panels line up with the report's time axes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hilbench.recording.bus_log import iter_samples

MCAP_NAME = "bus.mcap"
TOPIC_PREFIX = "/hil/"


def _json_type(value: Any) -> dict[str, Any]:
    if value is None:
        return {"type": "null"}
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, int | float):
        return {"type": "number"}
    if isinstance(value, str):
        return {"type": "string"}
    if isinstance(value, Mapping):
        return {"type": "object", "properties": {k: _json_type(v) for k, v in value.items()}}
    if isinstance(value, list):
        items: dict[str, Any] = {}
        for v in value:
            items = _merge(items, _json_type(v))
        return {"type": "array", "items": items}
    return {}


def _types(schema: dict[str, Any]) -> set[str]:
    t = schema.get("type", ())
    return {t} if isinstance(t, str) else set(t)


def _without_null(schema: dict[str, Any]) -> dict[str, Any]:
    rest = sorted(_types(schema) - {"null"})
    if not rest:
        return {}
    return {**schema, "type": rest[0] if len(rest) == 1 else rest}


def _merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """A schema admitting what `a` and `b` admit; a field seen only sometimes stays optional."""
    if not a or a == b:
        return b
    if not b:
        return a
    ta, tb = _types(a), _types(b)
    if "null" in ta | tb and len((ta | tb) - {"null"}) == 1 and (ta | tb) & {"object", "array"}:
        # An optional table or list (`outline` is null until the chair touches something).
        merged = _merge(_without_null(a), _without_null(b))
        return {**merged, "type": sorted(_types(merged) | {"null"})}
    if ta == tb == {"object"}:
        props = dict(a.get("properties", {}))
        for k, v in b.get("properties", {}).items():
            props[k] = _merge(props[k], v) if k in props else v
        return {"type": "object", "properties": props}
    if ta == tb == {"array"}:
        return {"type": "array", "items": _merge(a.get("items", {}), b.get("items", {}))}
    if ta | tb <= {"null", "boolean", "number", "string"}:
        # A field that is sometimes null (a sonar reading with nothing in range) or mixed.
        return {"type": sorted(ta | tb)}
    return {}  # composite and scalar mixed: admit anything rather than mislabel it


def schema_for(samples: list[Mapping[str, Any]]) -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) covering every sample of one key."""
    merged: dict[str, Any] = {}
    for p in samples:
        merged = _merge(merged, _json_type(p))
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **merged}


def export_mcap(run_dir: Path, out: Path | None = None) -> Path:
    """Write run_dir/bus.mcap (or `out`) from run_dir/bus.jsonl; returns its path.

    Topics are ``/hil/<key>`` (e.g. ``/hil/plant/state``), message encoding ``json``,
    schema encoding ``jsonschema``.
    """
    import orjson
    from mcap.writer import CompressionType, Writer  # imported here: only exports need it

    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / MCAP_NAME
    samples = list(iter_samples(run_dir))
    by_key: dict[str, list[Mapping[str, Any]]] = {}
    for key, p in samples:
        by_key.setdefault(key, []).append(p)
    with open(out, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="", library="hilbench")
        channels: dict[str, int] = {}
        for key in sorted(by_key):
            schema = schema_for(by_key[key])
            schema_id = writer.register_schema(
                name=key.replace("/", "_"), encoding="jsonschema",
                data=json.dumps(schema).encode())
            channels[key] = writer.register_channel(
                topic=TOPIC_PREFIX + key, message_encoding="json", schema_id=schema_id)
        last_ns = 0
        sequence: dict[str, int] = dict.fromkeys(by_key, 0)
        for key, p in samples:
            t = p.get("t") if isinstance(p, Mapping) else None
            # Samples without a time keep the last one seen; MCAP needs a log time for each.
            # A frame received a hair before t = 0 (negative sim time) is logged at 0: MCAP
            # times are unsigned.
            if isinstance(t, int | float) and not isinstance(t, bool):
                last_ns = max(0, round(t * 1e9))
            writer.add_message(channel_id=channels[key], log_time=last_ns, publish_time=last_ns,
                               sequence=sequence[key],
                               data=orjson.dumps(p))
            sequence[key] += 1
        writer.finish()
    return out
