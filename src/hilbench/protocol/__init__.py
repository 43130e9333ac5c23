"""The bench's wire protocols: the CAN contract (docs/contracts/can.md) and the ultrasonic
MAVLink profile (docs/contracts/ultrasonic-mavlink.md), both encoded and decoded through
their libraries (cantools, pymavlink)."""

from hilbench.protocol.can_codec import (
    CounterCheck,
    CounterSender,
    DecodedFrame,
    FrameValidator,
    WheelchairCan,
    crc8_sae_j1850,
    dbc_path,
)
from hilbench.protocol.mavlink_framing import MavlinkFramer
from hilbench.protocol.ultrasonic import (
    Heartbeat,
    Reading,
    UltrasonicDecoder,
    UltrasonicEncoder,
)

__all__ = [
    "CounterCheck",
    "CounterSender",
    "DecodedFrame",
    "FrameValidator",
    "Heartbeat",
    "MavlinkFramer",
    "Reading",
    "UltrasonicDecoder",
    "UltrasonicEncoder",
    "WheelchairCan",
    "crc8_sae_j1850",
    "dbc_path",
]
