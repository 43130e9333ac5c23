"""Fault specs and the injector, channel by channel, without a run."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest

from hilbench.faults.injector import (
    CAN_ERR_BUSOFF,
    CAN_ERR_RESTARTED,
    PARKED,
    make_channels,
)
from hilbench.faults.serial_line import split_frames, uart_misread
from hilbench.faults.spec import KINDS, FaultSpecError, kinds_table, parse_fault_arg, validate_spec
from hilbench.protocol.can_codec import CounterSender, WheelchairCan
from hilbench.protocol.ultrasonic import Reading, UltrasonicDecoder, UltrasonicEncoder
from hilbench.world.geometry import Circle, World

CODEC = WheelchairCan()


def one(kind: str, target: str, start: float = 1.0, duration: float | None = None,
        seed: int = 7, **params):
    table = {"kind": kind, "target": target, "start": start, **params}
    if duration is not None:
        table["duration"] = duration
    return make_channels([table], seed)


# ------------------------------------------------------------------------- spec

def test_cli_form_round_trips_to_a_table() -> None:
    assert parse_fault_arg("sonar_off:sensor3@4+2.5") == {
        "kind": "sonar_off", "target": "sensor3", "start": 4, "duration": 2.5}
    assert parse_fault_arg("can_drop:joystick@1,rate=0.25") == {
        "kind": "can_drop", "target": "joystick", "start": 1, "rate": 0.25}
    assert parse_fault_arg("can_babble:bus@0+1,id=0x010") == {
        "kind": "can_babble", "target": "bus", "start": 0, "duration": 1, "id": 16}
    assert parse_fault_arg("driver_let_go:driver") == {
        "kind": "driver_let_go", "target": "driver", "start": 0.0}


@pytest.mark.parametrize("text, field", [
    ("sonar_off", "--fault"), ("sonar_off:all@soon", "--fault"),
    ("can_drop:joystick@1+x", "--fault duration"), ("can_drop:joystick@1,rate", "--fault"),
])
def test_cli_form_errors_name_the_problem(text: str, field: str) -> None:
    with pytest.raises(FaultSpecError) as e:
        parse_fault_arg(text)
    assert e.value.field.startswith(field.split()[0])
    assert any(hint in str(e.value) for hint in ("KIND:TARGET", "seconds", "name=value"))


def test_errors_name_index_field_and_what_is_valid() -> None:
    good = {"kind": "can_drop", "target": "joystick", "start": 1}
    with pytest.raises(FaultSpecError) as e:
        make_channels([good, good, {**good, "rate": 3}], seed=0)
    assert e.value.field == "faults[2].rate"
    assert str(e.value) == "faults[2].rate: must be in [0, 1] (got 3)"
    cases = [
        ({"kind": "sonar_of", "target": "all"}, "faults[0].kind", "sonar_off"),
        ({"kind": "sonar_off", "target": "sensor12"}, "faults[0].target", "sensor0..sensor11"),
        ({"kind": "can_drop", "target": "bus"}, "faults[0].target", "joystick, power_module"),
        ({"kind": "can_drop", "target": "joystick", "ratio": 1}, "faults[0].ratio", "rate"),
        ({"kind": "can_drop", "target": "joystick", "start": -1}, "faults[0].start", ">= 0"),
        ({"kind": "can_drop", "target": "joystick", "duration": 0}, "faults[0].duration", "> 0"),
        ({"kind": "sonar_ghost", "target": "all", "min": 1.0, "max": 0.5}, "faults[0].min",
         "max"),
        ({"kind": "can_drop", "target": "joystick", "rate": "half"}, "faults[0].rate", "[0, 1]"),
        ({"target": "joystick"}, "faults[0].kind", "required"),
    ]
    for table, field, hint in cases:
        with pytest.raises(FaultSpecError) as e:
            make_channels([table], seed=0)
        assert e.value.field == field, table
        assert hint in str(e.value), (table, str(e.value))


def test_every_kind_is_documented_and_validates_with_defaults() -> None:
    assert len(kinds_table()) == len(KINDS) >= 30
    for name, kind in KINDS.items():
        assert kind.doc and kind.px4 in ("off", "stuck", "garbage", "wrong", "slow", "delayed",
                                          "intermittent"), name
        target = "sensor0" if "sensorN" in kind.targets else kind.targets[0]
        spec = validate_spec({"kind": name, "target": target, "start": 1})
        assert set(spec.params) == set(kind.params)
        assert spec.active(1.0) and not spec.active(0.99) and spec.end == math.inf


# -------------------------------------------------------------------- ultrasonic

def _decode(data: bytes) -> list[Reading]:
    return [r for r in UltrasonicDecoder().feed(data) if isinstance(r, Reading)]


def test_sonar_off_removes_only_that_sensors_frames() -> None:
    ch = one("sonar_off", "sensor3", start=1.0, duration=1.0)
    scan = UltrasonicEncoder().scan(1000, [1.0] * 12)
    assert {r.sensor_id for r in _decode(ch.ultrasonic_bytes(0.5, scan))} == set(range(12))
    assert {r.sensor_id for r in _decode(ch.ultrasonic_bytes(1.5, scan))} == \
        set(range(12)) - {3}
    assert len(_decode(ch.ultrasonic_bytes(2.0, scan))) == 12  # over at start + duration
    hb = UltrasonicEncoder().heartbeat()
    assert one("sonar_off", "all").ultrasonic_bytes(1.5, hb + scan) == hb  # heartbeats stay


def test_sonar_reading_faults() -> None:
    d = [1.0, None] + [2.0] * 10
    q = [100] * 12
    stuck = one("sonar_stuck", "sensor0")
    stuck.ultrasonic_readings(0.5, d, q)
    assert stuck.ultrasonic_readings(1.0, d, q)[0][0] == 1.0
    assert stuck.ultrasonic_readings(1.1, [0.3] * 12, q)[0][0] == 1.0  # frozen
    assert one("sonar_stuck", "all", value=0.7).ultrasonic_readings(1.5, d, q)[0][1] == 0.7
    noisy = one("sonar_noise", "sensor2", sigma=0.1)
    values = [noisy.ultrasonic_readings(1 + k * 0.05, d, q)[0][2] for k in range(400)]
    assert statistics.mean(values) == pytest.approx(2.0, abs=0.02)
    assert statistics.stdev(values) == pytest.approx(0.1, rel=0.15)
    ghost = one("sonar_ghost", "all", rate=0.5, min=0.3, max=0.4)
    hits = [r for k in range(100)
            for r in ghost.ultrasonic_readings(1 + k * 0.05, [None] * 12, q)[0] if r is not None]
    assert 450 <= len(hits) <= 750 and all(0.3 <= h <= 0.4 for h in hits)
    assert one("sonar_miss", "all").ultrasonic_readings(1.0, d, q)[0] == [None] * 12


def test_sonar_delay_reports_what_it_saw_delay_ago() -> None:
    ch = one("sonar_delay", "all", start=1.0, delay=0.5)
    q = [100] * 12
    out = {}
    for k in range(60):
        t = k * 0.05
        out[round(t, 2)] = ch.ultrasonic_readings(t, [t] * 12, q)[0][0]
    assert out[0.9] == pytest.approx(0.9)  # not yet active
    assert out[2.0] == pytest.approx(1.5)
    assert out[2.9] == pytest.approx(2.4)


def test_sonar_unplug_window() -> None:
    ch = one("sonar_unplug", "board", start=2.0, duration=1.5)
    assert [ch.ultrasonic_plugged(t) for t in (1.9, 2.0, 3.4, 3.5)] == [True, False, False, True]


def test_stream_faults_garble_what_the_decoder_accepts() -> None:
    enc = UltrasonicEncoder()
    stream = b"".join(enc.scan(k * 50, [1.0] * 12) for k in range(20))
    assert len(_decode(stream)) == 240
    flipped = one("sonar_bitflip", "stream", rate=0.01).ultrasonic_bytes(1.0, stream)
    assert len(flipped) == len(stream) and 100 < len(_decode(flipped)) < 240
    cut = one("sonar_truncate", "stream", rate=0.5).ultrasonic_bytes(1.0, stream)
    assert len(cut) < len(stream) and 60 < len(_decode(cut)) < 180
    junk = one("sonar_garbage", "stream", rate=1.0, length=10).ultrasonic_bytes(1.0, stream)
    assert len(junk) == len(stream) + 2400
    assert len(_decode(junk)) >= 230  # the decoder resynchronises over junk
    assert len(_decode(one("sonar_baud", "stream", baud=115200).ultrasonic_bytes(1.0,
                                                                                 stream))) == 0


def test_uart_at_the_right_baud_reads_every_byte() -> None:
    data = bytes(range(256)) * 3
    assert uart_misread(data, 230400, 230400) == data
    assert uart_misread(data, 230400 * 1.02, 230400) == data  # 2% clock error is within 8N1
    assert uart_misread(data, 115200, 230400) != data


def test_split_frames_keeps_every_byte_in_order() -> None:
    enc = UltrasonicEncoder()
    stream = b"junk" + enc.heartbeat() + enc.scan(0, [1.0] * 12) + b"\xfd\x05"
    pieces, rest = split_frames(stream)
    assert b"".join(pieces) + rest == stream
    assert pieces[0] == b"junk" and rest == b"\xfd\x05" and len(pieces) == 14


# --------------------------------------------------------------------------- CAN

def _demand(counter: int) -> tuple[int, bytes]:
    return CODEC.encode("JOYSTICK_DEMAND", {"v_d": 0.5, "w_d": 0.1}, counter)


def test_can_frame_faults() -> None:
    fid, data = _demand(5)
    share = [len(one("can_drop", "joystick", rate=0.3, seed=s).can_tx(
        "joystick", "JOYSTICK_DEMAND", fid, data, 2.0)) for s in range(400)]
    assert 0.6 < sum(share) / 400 < 0.8
    assert one("can_drop", "joystick").can_tx("power_module", "ODOMETRY", fid, data, 2.0)
    late = one("can_delay", "joystick", delay=0.2).can_tx("joystick", "JOYSTICK_DEMAND", fid,
                                                           data, 2.0)
    assert [f.delay for f in late] == [0.2]
    twice = one("can_duplicate", "joystick").can_tx("joystick", "JOYSTICK_DEMAND", fid, data, 2)
    assert [f.data for f in twice] == [data, data]
    held = one("can_reorder", "joystick", rate=1.0).can_tx("joystick", "JOYSTICK_DEMAND", fid,
                                                            data, 2.0)
    assert held[0].delay > 0.02  # behind the next frame, 20 ms later


def test_frozen_counter_keeps_a_valid_crc_and_bad_crc_breaks_it() -> None:
    ch = one("can_frozen_counter", "joystick")
    sender = CounterSender()
    outs = []
    for k in range(5):
        fid, data = CODEC.encode("JOYSTICK_DEMAND", {"v_d": 0.1 * k, "w_d": 0.0}, sender.next())
        outs += ch.can_tx("joystick", "JOYSTICK_DEMAND", fid, data, 1.0 + 0.02 * k)
    frames = [CODEC.decode(f.frame_id, f.data) for f in outs]
    assert len({f.counter for f in frames}) == 1 and all(f.crc_ok for f in frames)
    assert frames[-1].signals["v_d"] == pytest.approx(0.4)
    bad = one("can_bad_crc", "joystick")
    for k in range(50):
        fid, data = _demand(k)
        (out,) = bad.can_tx("joystick", "JOYSTICK_DEMAND", fid, data, 1.0)
        assert out.data != data and not CODEC.decode(fid, out.data).crc_ok


def test_silence_error_frames_bus_off_and_babble() -> None:
    silent = one("can_silent", "power_module", duration=1.0)
    assert [silent.sender_silent("power_module", t) for t in (0.5, 1.5, 2.5)] == \
        [False, True, False]
    assert not silent.sender_silent("joystick", 1.5)
    errors = one("can_error_frames", "bus", start=1.0, duration=2.0, rate=50)
    frames = [f for k in range(400) for f in errors.can_extra(k * 0.01)]
    assert 95 <= len(frames) <= 101 and all(f.is_error_frame for f in frames)
    off = one("can_bus_off", "bus", start=1.0, duration=1.0)
    events = [(round(k * 0.01, 2), f.frame_id) for k in range(300) for f in off.can_extra(k * 0.01)]
    assert events == [(1.0, CAN_ERR_BUSOFF), (2.0, CAN_ERR_RESTARTED)]
    assert off.sender_silent("joystick", 1.5) and off.sender_silent("power_module", 1.5)
    babble = one("can_babble", "bus", rate=4000, id=0)
    flood = [f for k in range(100, 200) for f in babble.can_extra(k * 0.01)]
    assert 3900 <= len(flood) <= 4000 and {f.frame_id for f in flood} == {0}
    fid, data = _demand(1)
    assert babble.can_tx("joystick", "JOYSTICK_DEMAND", fid, data, 1.5) == []
    polite = one("can_babble", "bus", rate=400, id=0)
    assert polite.can_tx("joystick", "JOYSTICK_DEMAND", fid, data, 1.5)


# ----------------------------------------------------------------- driver, world, plant

def test_driver_faults() -> None:
    assert one("driver_let_go", "driver").driver_demand(1.5, 0.5, 0.2) == (0.0, 0.0)
    assert one("driver_wrong_way", "driver").driver_demand(1.5, 0.5, 0.2) == (-0.5, -0.2)
    assert one("driver_spasm", "driver", v=1.0, w=0.0).driver_demand(1.5, 0.1, 0.2) == \
        (0.54, 0.0)
    tremor = one("driver_tremor", "driver", amplitude=0.3, frequency=5.0)
    v = np.array([tremor.driver_demand(1 + k * 0.02, 0.2, 0.0)[0] for k in range(500)])
    assert v.std() == pytest.approx(0.3 * 0.54 / math.sqrt(2), rel=0.1)
    spectrum = np.abs(np.fft.rfft(v - v.mean()))
    assert np.fft.rfftfreq(v.size, 0.02)[spectrum.argmax()] == pytest.approx(5.0, abs=0.2)
    strong = one("driver_tremor", "driver", amplitude=1.0)
    for k in range(200):
        a, b = strong.driver_demand(1 + k * 0.02, 0.54, 0.0)
        assert (a / 0.54) ** 2 + b ** 2 <= 1 + 1e-9  # never beyond full deflection


def test_world_popup_and_crossing() -> None:
    world = World([Circle(10, 10, 0.1)])
    pop = one("world_popup", "world", start=1.0, duration=1.0, ahead=1.0, radius=0.2)
    pop.observe_state(1.0, {"x": 2.0, "y": 1.0, "heading": math.pi / 2, "v": 0.5})
    pop.world_step(0.5, world)
    assert len(world.obstacles) == 1
    pop.world_step(1.0, world)
    o = world.obstacles[1]
    assert (o.x, o.y, o.radius) == pytest.approx((2.0, 1.0 + 0.55 + 1.0 + 0.2, 0.2))
    (placed,) = [e for e in pop.poll_events(1.0) if e["event"] == "placed"]
    assert placed["ahead"] == pytest.approx(1.0) and placed["chair_v"] == 0.5
    pop.world_step(2.0, world)
    assert world.obstacles[1].x == PARKED
    walk = one("world_crossing", "world", start=1.0, ahead=2.0, side=3.0, speed=1.0)
    w2 = World()
    walk.observe_state(1.0, {"x": 0.0, "y": 0.0, "heading": 0.0, "v": 0.5})
    walk.world_step(1.0, w2)
    walk.world_step(2.5, w2)
    assert (w2.obstacles[0].x, w2.obstacles[0].y) == pytest.approx((2.0, 1.5))


class FakeModel:
    """What the plant faults use of hilbench.plant.fmu.ChairModel."""

    def __init__(self) -> None:
        self.defaults = {"tau_v": 0.5, "tau_w": 0.3, "motor_gain_left": 1.0}
        self.values = {**self.defaults, "tau_v": 0.6}  # the run set tau_v
        self.set: list[tuple[str, float]] = []

    def get_parameter(self, name: str) -> float:
        return self.values[name]

    def set_parameter(self, name: str, value: float) -> None:
        self.set.append((name, value))
        self.values[name] = value


def test_plant_faults_change_and_restore() -> None:
    slope = one("plant_slope", "chair", start=1.0, duration=1.0, slope_deg=10)
    model = FakeModel()
    assert slope.plant_step(0.5, model) == {}
    assert slope.plant_step(1.5, model)["slope"] == pytest.approx(math.radians(10))
    assert slope.plant_step(2.0, model) == {"slope": 0.0}
    assert slope.plant_step(2.5, model) == {}
    taus = one("plant_time_constants", "chair", start=1.0, duration=1.0, tau_v=2.0, tau_w=1.0)
    for t in (0.5, 1.0, 1.5, 2.0, 2.5):
        taus.plant_step(t, model)
    assert model.set == [("tau_v", 2.0), ("tau_w", 1.0), ("tau_v", 0.6), ("tau_w", 0.3)]
    weak = one("plant_weak_motor", "left", gain=0.5)
    model = FakeModel()
    weak.plant_step(1.0, model)
    weak.plant_step(1.1, model)
    assert model.set == [("motor_gain_left", 0.5)]


# ----------------------------------------------------------------------- timeline

def test_same_seed_same_faults_other_seed_other_faults() -> None:
    def run(seed: int) -> list[int]:
        ch = make_channels([{"kind": "can_drop", "target": "joystick", "rate": 0.5},
                            {"kind": "sonar_ghost", "target": "all"}], seed)
        fid, data = _demand(1)
        drops = [len(ch.can_tx("joystick", "JOYSTICK_DEMAND", fid, data, k * 0.02))
                 for k in range(100)]
        ghosts = [r is not None for k in range(50)
                  for r in ch.ultrasonic_readings(k * 0.05, [None] * 12, [100] * 12)[0]]
        return drops + ghosts

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_events_and_description() -> None:
    ch = one("can_silent", "joystick", start=1.0, duration=0.5)
    assert ch.poll_events(0.5) == []
    ch.sender_silent("joystick", 1.2)
    (on,) = ch.poll_events(1.0)
    assert (on["event"], on["kind"], on["target"]) == ("on", "can_silent", "joystick")
    (off,) = ch.poll_events(1.5)
    assert off["event"] == "off" and off["effects"] == 1
    (d,) = ch.describe()
    assert d["kind"] == "can_silent" and d["duration"] == 0.5 and d["channel"] == "can"


def test_rewrite_reading_changes_only_the_reading() -> None:
    from hilbench.faults.serial_line import rewrite_reading

    enc = UltrasonicEncoder()
    pieces, _ = split_frames(enc.heartbeat() + enc.scan(50, [1.0] * 11 + [None]))
    same = [rewrite_reading(p, lambda k, d, q: (d, q)) for p in pieces]
    assert same == pieces  # identity: byte for byte, sequence numbers included
    moved = _decode(b"".join(rewrite_reading(p, lambda k, d, q: (0.25 * (k == 2) or d, q))
                             for p in pieces))
    assert [r.distance_m for r in moved][:4] == [1.0, 1.0, 0.25, 1.0]
    assert moved[11].distance_m is None


def test_sensor_reading_applies_per_sensor_and_delays_per_sensor() -> None:
    ch = make_channels([{"kind": "sonar_delay", "target": "all", "start": 1.0, "delay": 0.2},
                        {"kind": "sonar_miss", "target": "sensor3", "start": 0.0}], seed=0)
    assert ch.rewrites_readings(0.5)
    assert ch.sensor_reading(0.5, 3, 1.0, 100) == (None, 100)
    for k in range(30):
        t = k * 0.05
        out = ch.sensor_reading(t, 1, t, 100)
    assert out[0] == pytest.approx(1.45 - 0.2)
