"""The CAN wire contract: encode and decode through `hilbench/protocol/wheelchair.dbc`.

The contract in words is docs/contracts/can.md.

Every frame is 8 bytes and ends with an alive counter (byte 6) and a CRC-8/SAE-J1850 over
bytes 0..6 (byte 7). The packing is cantools', from the DBC; this module only adds the
counter/CRC rules the DBC cannot express.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cantools
from cantools.database.can import Database, Message, Signal

from hilbench.resources import DBC_PATH

#: The two trailer signals every message in the contract carries.
COUNTER_SIGNAL = "counter"
CRC_SIGNAL = "crc"
FRAME_LENGTH = 8
#: Bytes covered by the CRC: all but the CRC byte itself.
CRC_COVERED_BYTES = 7

_CRC8_POLY = 0x1D
_CRC8_INIT = 0xFF
_CRC8_XOROUT = 0xFF
#: Tolerance for snapping the DBC's printed range limits (-32.768 / 0.001) to integers.
_SNAP = 1e-6


def _crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC8_POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, no reflection); b"123456789" -> 0x4B."""
    crc = _CRC8_INIT
    for byte in data:
        crc = _CRC8_TABLE[crc ^ byte]
    return crc ^ _CRC8_XOROUT


def dbc_path() -> Path:
    """Path of the contract's DBC file, shipped in the package (`hilbench/protocol/`)."""
    return DBC_PATH


@dataclass
class DecodedFrame:
    """One received frame: its payload signals (physical units) and its trailer's verdict."""

    name: str
    frame_id: int
    signals: dict[str, float]
    counter: int
    crc_ok: bool


@dataclass(frozen=True)
class _Layout:
    """One message's encoding, worked out from the DBC once at start-up.

    The bench sends and receives every frame through these tables: cantools' own encode and
    decode cost ~10 us a call, shifting and masking Python ints from the DBC's layout ~2 us.
    Only little-endian integer signals qualify; a message with any other kind of signal is
    packed by cantools itself (`fast` False).
    """

    message: Message
    payload: frozenset[str]
    # (name, scale, offset, lowest raw, highest raw, "MESSAGE.signal", bit shift, bit mask)
    # of each payload signal, in DBC order.
    fields: tuple[tuple[str, float, float, int, int, str, int, int], ...]
    # The frame with only the CRC signal set to c, as a little-endian integer: the CRC's
    # bits are its own, so OR-ing this into the body encoded with crc = 0 is the frame.
    crc_bits: tuple[int, ...]
    fast: bool
    counter_shift: int
    crc_shift: int
    # (name, bit shift, bit mask, sign bit or 0, scale, offset) of each payload signal in
    # DBC order, for decoding; the scale and offset are the conversion's own objects so the
    # arithmetic is cantools' (raw * scale + offset).
    unpack: tuple[tuple[str, int, int, int, float, float], ...]


def _layout(message: Message) -> _Layout:
    payload = frozenset(s.name for s in message.signals if s.name not in (COUNTER_SIGNAL,
                                                                         CRC_SIGNAL))
    fast = all(s.byte_order == "little_endian" and not s.is_float for s in message.signals)
    fields = tuple(
        (s.name, float(s.scale), float(s.offset), *_raw_limits(s), f"{message.name}.{s.name}",
         s.start, (1 << s.length) - 1)
        for s in message.signals if s.name in payload
    )
    zeros = {s.name: 0 for s in message.signals}
    crc_bits = tuple(
        int.from_bytes(message.encode({**zeros, CRC_SIGNAL: c}, scaling=False, strict=True),
                       "little")
        for c in range(256)
    )
    counter, crc = (message.get_signal_by_name(n) for n in (COUNTER_SIGNAL, CRC_SIGNAL))
    unpack = tuple(
        (s.name, s.start, (1 << s.length) - 1, (1 << (s.length - 1)) if s.is_signed else 0,
         s.conversion.scale, s.conversion.offset)
        for s in message.signals if s.name in payload
    )
    # The trailer is bytes 6 and 7, unsigned (WheelchairCan checks it when loading).
    return _Layout(message, payload, fields, crc_bits, fast, counter.start, crc.start, unpack)


@functools.lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int) -> tuple[Database, dict[str, Message], dict[int, Message],
                                              dict[str, _Layout], dict[int, _Layout]]:
    """The database at `path` parsed and checked once per version of the file (~9 ms a
    parse; a run opens it in three nodes). Shared read-only between WheelchairCan objects."""
    del mtime_ns  # part of the cache key: an edited file is parsed again
    db: Database = cantools.database.load_file(path)
    by_name: dict[str, Message] = {m.name: m for m in db.messages}
    by_id: dict[int, Message] = {m.frame_id: m for m in db.messages}
    for message in db.messages:
        names = {s.name for s in message.signals}
        if message.length != FRAME_LENGTH or not {COUNTER_SIGNAL, CRC_SIGNAL} <= names:
            raise ValueError(
                f"{path}: message {message.name} must be {FRAME_LENGTH} bytes with "
                f"'{COUNTER_SIGNAL}' and '{CRC_SIGNAL}' signals (docs/contracts/can.md)"
            )
        trailer = [message.get_signal_by_name(n) for n in (COUNTER_SIGNAL, CRC_SIGNAL)]
        if [(s.start, s.length, s.byte_order, s.is_signed) for s in trailer] != [
                (48, 8, "little_endian", False), (56, 8, "little_endian", False)]:
            raise ValueError(
                f"{path}: message {message.name}: '{COUNTER_SIGNAL}' must be byte 6 and "
                f"'{CRC_SIGNAL}' byte 7, unsigned 8-bit Intel (docs/contracts/can.md)"
            )
    layouts: dict[str, _Layout] = {m.name: _layout(m) for m in db.messages}
    layout_by_id = {lay.message.frame_id: lay for lay in layouts.values()}
    return db, by_name, by_id, layouts, layout_by_id


class WheelchairCan:
    """Encoder/decoder for the four messages of the contract, backed by the cantools database."""

    def __init__(self, dbc: Path | None = None) -> None:
        path = Path(dbc) if dbc is not None else dbc_path()
        if not path.is_file():
            raise FileNotFoundError(
                f"CAN database not found at {path}; pass dbc= the path of wheelchair.dbc"
            )
        (self.db, self._by_name, self._by_id, self._layouts,
         self._layout_by_id) = _load(str(path.resolve()), path.stat().st_mtime_ns)

    @property
    def message_names(self) -> list[str]:
        """Names of the messages in the database."""
        return list(self._by_name)

    def payload_signals(self, name: str) -> list[str]:
        """The signals a caller supplies for `name` (all but counter and crc)."""
        message = self._message(name)
        return [s.name for s in message.signals if s.name not in (COUNTER_SIGNAL, CRC_SIGNAL)]

    def frame_id(self, name: str) -> int:
        """Arbitration id of the message called `name`."""
        return self._message(name).frame_id

    def name_of(self, frame_id: int) -> str | None:
        """Message name for an arbitration id, None if the contract has no such id."""
        message = self._by_id.get(frame_id)
        return message.name if message is not None else None

    def encode(self, name: str, signals: dict[str, float], counter: int) -> tuple[int, bytes]:
        """Pack `signals` of message `name` with `counter` and the CRC; returns (id, 8 bytes).

        Values are rounded to the signal's resolution and clipped to its DBC range (a 40 m/s
        demand goes out as 32.767 m/s, not as a wrapped negative). Reserved bytes are 0.
        """
        layout = self._layouts.get(name)
        if layout is None:
            self._message(name)  # raises, naming the messages there are
        assert layout is not None
        payload = layout.payload
        if signals.keys() != payload:
            missing = sorted(payload - signals.keys())
            if missing:
                raise ValueError(
                    f"{name}: missing signal(s) {', '.join(missing)}; supply every one of "
                    f"{', '.join(sorted(payload))}"
                )
            unknown = sorted(signals.keys() - payload)
            raise ValueError(
                f"{name}: unknown signal(s) {', '.join(unknown)}; the message carries "
                f"{', '.join(sorted(payload))} (counter and crc are added by encode)"
            )
        if not 0 <= int(counter) <= 255 or int(counter) != counter:
            raise ValueError(f"{name}: counter must be an integer 0..255, got {counter!r}")
        return layout.message.frame_id, _pack(layout, [signals[f[0]] for f in layout.fields],
                                              counter)

    def packer(self, name: str) -> Callable[[Sequence[float], int], bytes]:
        """A packer for message `name`: (payload values in DBC order, counter) -> 8 bytes.

        The same bytes as `encode` without its per-call checks of the signal names: for a
        node that sends one message every tick (the order is `payload_signals(name)`).
        """
        layout = self._layouts.get(name)
        if layout is None:
            self._message(name)
        assert layout is not None
        n = len(layout.fields)

        def pack(values: Sequence[float], counter: int) -> bytes:
            if len(values) != n:
                raise ValueError(f"{name}: expected {n} values "
                                 f"({', '.join(self.payload_signals(name))}), got {len(values)}")
            if not 0 <= int(counter) <= 255 or int(counter) != counter:
                raise ValueError(f"{name}: counter must be an integer 0..255, got {counter!r}")
            return _pack(layout, values, counter)

        return pack

    def decode(self, frame_id: int, data: bytes) -> DecodedFrame | None:
        """Unpack a received frame; None for an id outside the contract or a length other than 8.

        A frame whose CRC does not match is still decoded (crc_ok False) so callers can log
        what arrived; it is not valid and must not be acted on.
        """
        fields = self.unpack(frame_id, data)
        if fields is None:
            return None
        signals, counter, crc_ok = fields
        return DecodedFrame(name=self._layout_by_id[frame_id].message.name, frame_id=frame_id,
                            signals=signals, counter=counter, crc_ok=crc_ok)

    def unpack(self, frame_id: int, data: bytes) -> tuple[dict[str, float], int, bool] | None:
        """`decode` as (signals, counter, crc_ok), without the DecodedFrame: for every frame
        the bench receives."""
        layout = self._layout_by_id.get(frame_id)
        if layout is None or len(data) != FRAME_LENGTH:
            return None
        data = bytes(data)
        if layout.fast:
            frame = int.from_bytes(data, "little")
            signals: dict[str, float] = {}
            for name, shift, mask, sign, scale, offset in layout.unpack:
                raw = (frame >> shift) & mask
                if raw & sign:
                    raw -= sign << 1
                signals[name] = float(raw * scale + offset)
            counter = (frame >> layout.counter_shift) & 0xFF
            crc = (frame >> layout.crc_shift) & 0xFF
        else:
            values = layout.message.decode(data, decode_choices=False, scaling=True)
            counter = int(values.pop(COUNTER_SIGNAL))
            crc = int(values.pop(CRC_SIGNAL))
            signals = {k: float(v) for k, v in values.items()}
        return signals, counter, crc == crc8_sae_j1850(data[:CRC_COVERED_BYTES])

    def _message(self, name: str) -> Message:
        try:
            return self._by_name[name]
        except KeyError:
            raise ValueError(
                f"unknown CAN message {name!r}; the contract has {', '.join(self._by_name)}"
            ) from None


def _pack(layout: _Layout, values: Sequence[float], counter: int) -> bytes:
    """The frame of `values` (payload signals in DBC order) with `counter` and its CRC."""
    if not layout.fast:
        raw = {f[0]: _scaled_to_raw(float(v), *f[1:6]) for f, v in zip(layout.fields, values,
                                                                       strict=True)}
        raw[COUNTER_SIGNAL] = int(counter)
        raw[CRC_SIGNAL] = 0
        # Every raw value is already within its signal's range, so cantools' checks
        # (strict) would only repeat them.
        body = layout.message.encode(raw, scaling=False, padding=False, strict=False)
        frame = int.from_bytes(body, "little")
    else:
        frame = (int(counter) & 0xFF) << layout.counter_shift
        for (_n, scale, offset, lo_raw, hi_raw, where, shift, mask), value in zip(
                layout.fields, values, strict=True):
            value = float(value)
            if value - value == 0.0:  # finite: _scaled_to_raw inlined (it is every frame)
                raw = round((value - offset) / scale)
                raw = lo_raw if raw < lo_raw else hi_raw if raw > hi_raw else raw
            else:
                raw = _scaled_to_raw(value, scale, offset, lo_raw, hi_raw, where)
            frame |= (raw & mask) << shift
        body = frame.to_bytes(FRAME_LENGTH, "little")
    crc = _CRC8_INIT
    for byte in body[:CRC_COVERED_BYTES]:
        crc = _CRC8_TABLE[crc ^ byte]
    frame |= layout.crc_bits[crc ^ _CRC8_XOROUT]
    return frame.to_bytes(FRAME_LENGTH, "little")


def _raw_limits(signal: Signal) -> tuple[int, int]:
    """The lowest and highest raw value of `signal`: its bit field and its DBC range."""
    scale, offset = float(signal.scale), float(signal.offset)
    bits = signal.length
    if signal.is_signed:
        lo_raw, hi_raw = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    else:
        lo_raw, hi_raw = 0, (1 << bits) - 1
    # The DBC range may be narrower than the bit field (state is 0..3 in 8 bits): honour both.
    if signal.minimum is not None:
        lo_raw = max(lo_raw, math.ceil((signal.minimum - offset) / scale - _SNAP))
    if signal.maximum is not None:
        hi_raw = min(hi_raw, math.floor((signal.maximum - offset) / scale + _SNAP))
    return lo_raw, hi_raw


def _scaled_to_raw(value: float, scale: float, offset: float, lo_raw: int, hi_raw: int,
                   where: str) -> int:
    """Physical value -> raw integer, rounded to the resolution and clipped to [lo, hi]."""
    if math.isnan(value):  # NaN has no sensible raw value; refuse rather than send garbage.
        raise ValueError(f"{where}: value is NaN; supply a number")
    if math.isinf(value):
        return hi_raw if value > 0 else lo_raw
    return min(max(round((value - offset) / scale), lo_raw), hi_raw)


class CounterSender:
    """The alive counter of one sending id: 0, 1, ..., 255, 0, ..."""

    def __init__(self, start: int = 0) -> None:
        if not 0 <= start <= 255:
            raise ValueError(f"counter start must be 0..255, got {start}")
        self._next = start

    def next(self) -> int:
        """The counter for the next frame."""
        value = self._next
        self._next = (self._next + 1) & 0xFF
        return value


class CounterCheck:
    """Receiver side of one id's alive counter.

    A counter equal to the previous frame's is a frozen sender (or a replayed frame): the
    frame is rejected. Any other value is accepted; a step other than +1 (mod 256) means
    frames were lost in between, which is counted in `lost` and `jumps` but does not by
    itself make the frame invalid (the frame is fresh and its CRC vouches for it).
    """

    def __init__(self) -> None:
        self.last: int | None = None
        self.repeats = 0
        self.jumps = 0
        self.lost = 0

    def accept(self, counter: int) -> bool:
        """True for a fresh counter, False for a repeat of the last one."""
        counter &= 0xFF
        if self.last is not None:
            step = (counter - self.last) & 0xFF
            if step == 0:
                self.repeats += 1
                return False
            if step != 1:
                self.jumps += 1
                self.lost += step - 1
        self.last = counter
        return True


class FrameValidator:
    """Validity of received frames: good CRC and a counter that is not a repeat.

    The rules are docs/contracts/can.md#validity.

    Keeps one CounterCheck per frame id; frames with a bad CRC do not advance the counter.
    """

    def __init__(self) -> None:
        self.counters: dict[int, CounterCheck] = {}
        self.crc_errors = 0

    def accept(self, frame: DecodedFrame) -> bool:
        """True if `frame` may be acted on."""
        if not frame.crc_ok:
            self.crc_errors += 1
            return False
        return self.counters.setdefault(frame.frame_id, CounterCheck()).accept(frame.counter)

    @property
    def repeats(self) -> int:
        """Frames rejected for a repeated counter, over all ids."""
        return sum(c.repeats for c in self.counters.values())
