"""The live view's topics and the JSON Schemas of the raw bus channels.

Every bus key ``K`` of docs/contracts/zenoh-keys.md is also a JSON channel ``/hil/K`` (the
same topics as bus.mcap), so Foxglove's plot and raw-message panels read the payloads as
recorded. The drawn topics use Foxglove's own protobuf schemas (hilbench.live.scene).
"""

from __future__ import annotations

from typing import Any

from hilbench import bus as keys
from hilbench.recording.mcap_export import TOPIC_PREFIX

#: Foxglove-typed topics.
SCENE = "/scene"  # foxglove.SceneUpdate: chair, obstacles, sonar cones, nearest label
TRANSFORMS = "/tf"  # foxglove.FrameTransform: world -> chair
TRAIL = "/chair/trail"  # foxglove.PosesInFrame: where the chair has been
SONAR = "/sonar/ranges"  # foxglove.LaserScan: the ring's readings from the chair's centre
EVENTS = "/events"  # foxglove.Log: run start/end, faults on/off, DUT events, verdicts
#: JSON: every run's verdicts once they are decided.
VERDICTS = "/hil/verdicts"
#: Bench's JSON key for fault events (published by hilbench.nodes.fault_node).
FAULT_EVENT = "faults/event"

_N = {"type": "number"}
_NN = {"type": ["number", "null"]}
_S = {"type": "string"}
_B = {"type": "boolean"}


def _object(**props: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "properties": props}


def _pose_fields() -> dict[str, dict[str, Any]]:
    return {"x": _N, "y": _N, "heading": _N, "v": _N, "w": _N}


#: Payload schemas of the contract's keys (docs/contracts/zenoh-keys.md); a key not here
#: gets one inferred from its first sample, when it first appears.
BUS_SCHEMAS: dict[str, dict[str, Any]] = {
    keys.CLOCK: _object(t=_N),
    keys.RUN_EVENT: _object(t=_N, event=_S, scenario=_S, seed=_N),
    keys.DRIVER_DEMAND: _object(t=_N, v_d=_N, w_d=_N),
    keys.PLANT_CMD: _object(t=_N, v_cmd=_N, w_cmd=_N, link=_B, rejected=_N),
    keys.PLANT_STATE: _object(t=_N, **_pose_fields(), omega_left=_N, omega_right=_N),
    "plant/parameter": _object(t=_N, name=_S, value=_N),
    keys.WORLD_CONTACT: _object(
        t=_N, clearance=_N, obstacle=_NN, collided=_B, **_pose_fields(),
        outline={"type": ["array", "null"], "items": {"type": "array", "items": _N}}),
    keys.SONAR_SCAN: _object(t=_N, d={"type": "array", "items": _NN},
                             q={"type": "array", "items": _N},
                             truth={"type": "array", "items": _NN}),
    FAULT_EVENT: _object(t=_N, event=_S, index=_N, kind=_S, target=_S, effects=_N),
    keys.DUT_EVENT: _object(t=_N, event=_S, returncode=_NN, description=_S),
}

VERDICTS_SCHEMA = _object(
    t=_N, run_id=_S, scenario=_S, seed=_N, passed=_B,
    verdicts={"type": "array", "items": _object(name=_S, passed=_B, detail=_S)})


def can_schema(signals: list[str]) -> dict[str, Any]:
    """A ``can/<MESSAGE>`` sample: the frame, its signals decoded through the DBC."""
    return _object(t=_N, id=_N, data=_S, signals=_object(**dict.fromkeys(signals, _N)),
                   counter=_N, crc_ok=_B)


def contract_schemas() -> dict[str, dict[str, Any]]:
    """Every key the contract names, with the DBC's messages as ``can/<MESSAGE>``."""
    from hilbench.protocol.can_codec import WheelchairCan

    codec = WheelchairCan()
    out = dict(BUS_SCHEMAS)
    for name in codec.message_names:
        out[keys.CAN_FRAME.format(name=name)] = can_schema(codec.payload_signals(name))
    return out


def bus_topic(key: str) -> str:
    """The live (and bus.mcap) topic of a bus key."""
    return TOPIC_PREFIX + key
