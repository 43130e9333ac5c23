"""The bench's CAN side: the joystick, the power module, and a monitor that puts every
frame on the Zenoh bus. All encoding goes through the DBC (hilbench.protocol.can_codec)."""

from __future__ import annotations

import queue
import threading
import time
from typing import Any

import can

from hilbench import bus as keys
from hilbench.clock import Listening
from hilbench.faults.base import CanFrameOut, Channels
from hilbench.nodes.base import Node, RunContext
from hilbench.nodes.can_load import FrameBudget
from hilbench.protocol.can_codec import CounterCheck, CounterSender, WheelchairCan
from hilbench.protocol.timing import LINK_LOSS_S


class FaultableSender:
    """Sends a node's frames through the fault hooks, holding delayed ones until due."""

    def __init__(self, sender: str, can_bus: can.BusABC, faults: Channels) -> None:
        self.sender, self.can_bus, self.faults = sender, can_bus, faults
        self.pending: list[tuple[float, CanFrameOut]] = []

    def send(self, name: str, frame_id: int, data: bytes, t: float) -> None:
        if self.faults.sender_silent(self.sender, t):
            return
        for out in self.faults.can_tx(self.sender, name, frame_id, data, t):
            if out.delay > 0:
                self.pending.append((t + out.delay, out))
            else:
                self._put(out)

    def flush(self, t: float) -> None:
        """Send the delayed frames that are due at `t`, in due order."""
        if not self.pending:
            return
        self.pending.sort(key=lambda p: p[0])
        while self.pending and self.pending[0][0] <= t + 1e-9:
            self._put(self.pending.pop(0)[1])

    def _put(self, out: CanFrameOut) -> None:
        msg = can.Message(arbitration_id=out.frame_id, data=out.data, is_extended_id=False,
                          is_error_frame=out.is_error_frame)
        # A full or erroring bus drops the frame, as a real controller's would (try rather
        # than contextlib.suppress: no context manager to build for every frame).
        try:  # noqa: SIM105
            self.can_bus.send(msg)
        except can.CanError:
            pass


class CanNode(Node):
    """A node on the run's CAN interface: opens its bus, maybe listens, closes both once.

    Subclasses open the bus with `open_bus` and, if they receive, hand frames to the
    clock with `listen`; `stop()` (idempotent) ends the listening, lets `on_close` take
    what arrived last, and shuts the bus down.
    """

    can_bus: can.BusABC | None = None
    listening: Listening | None = None

    def open_bus(self, ctx: RunContext, can_filters: list[dict[str, Any]] | None = None,
                 ) -> can.BusABC:
        """This node's bus on the run's interface (`can_filters` as python-can takes them)."""
        self.can_bus = ctx.can.bus(ctx.can_channel, can_filters=can_filters)
        return self.can_bus

    def listen(self, handlers: list[Any]) -> None:
        """Hand every frame this node's bus receives to `handlers`, on the run's clock."""
        self.listening = self.ctx.clock.listen(self.can_bus, handlers)

    def on_close(self) -> None:
        """Called once by `stop()` after listening ended, before the bus shuts down."""

    def stop(self) -> None:
        listening, self.listening = self.listening, None
        if listening is not None:
            listening.stop()
        bus, self.can_bus = self.can_bus, None
        if bus is not None:
            try:
                self.on_close()
            finally:  # a full disk (can.log) must not leave the socket open
                bus.shutdown()


#: A filter on an ID nobody uses: a send-only bus keeps its receive queue empty.
SEND_ONLY = [{"can_id": 0x7FF, "can_mask": 0x7FF, "extended": False}]


class JoystickNode(CanNode):
    """Sends the driver's latest demand as JOYSTICK_DEMAND every 20 ms."""

    name = "joystick"
    period = 0.02

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        codec = WheelchairCan()
        self.frame_id = codec.frame_id("JOYSTICK_DEMAND")
        # The demand sample's keys are the DBC's signal names (v_d, w_d).
        self.signals = codec.payload_signals("JOYSTICK_DEMAND")
        self.pack = codec.packer("JOYSTICK_DEMAND")
        self.counter = CounterSender()
        self.demand = ctx.bus.latest(keys.DRIVER_DEMAND)
        self.sender = FaultableSender(self.name, self.open_bus(ctx, SEND_ONLY), ctx.faults)

    def step(self, t: float) -> None:
        self.sender.flush(t)
        d = self.demand.get()
        values = [d[s] for s in self.signals] if d is not None else [0.0] * len(self.signals)
        self.sender.send("JOYSTICK_DEMAND", self.frame_id,
                         self.pack(values, self.counter.next()), t)


class PowerModuleNode(CanNode):
    """Plays the chair's power module (docs/contracts/can.md#power-module).

    Applies the last valid MOTOR_COMMAND to the plant, brakes after 100 ms
    without one, and sends ODOMETRY every 20 ms. A frame with a bad CRC or a
    repeated counter is not valid. Commands are taken as they arrive (a
    listener thread validates and stores them) so the bench adds no polling
    delay to the control loop; the plant picks up the latest at its step. The
    reversal-brake rule lives in the FMU, which models the drive electronics.
    """

    name = "power_module"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.codec = WheelchairCan()
        self.check = CounterCheck()
        self.odo_counter = CounterSender()
        self.clock = ctx.clock
        self.state = ctx.bus.latest(keys.PLANT_STATE)
        self.command_id = self.codec.frame_id("MOTOR_COMMAND")
        self.odometry_id = self.codec.frame_id("ODOMETRY")
        # The plant state's keys are the DBC's signal names (v, w).
        self.odometry_signals = self.codec.payload_signals("ODOMETRY")
        self.pack_odometry = self.codec.packer("ODOMETRY")
        can_bus = self.open_bus(ctx, [{"can_id": self.command_id, "can_mask": 0x7FF,
                                       "extended": False}])
        self._lock = threading.Lock()
        self.last_valid_t: float | None = None
        self.v_cmd = 0.0
        self.w_cmd = 0.0
        self.rejected = 0
        self.accepted = 0
        #: receipt latency of each accepted command: socket timestamp -> in our hands (s)
        self.receipt_latency: list[float] = []
        self._tick = 0
        self.sender = FaultableSender(self.name, can_bus, ctx.faults)
        # The CAN monitor reports a lost bus (bench_can); here it only must not spin.
        self.listen([self._on_frame, BusLostListener()])

    def _on_frame(self, msg: can.Message) -> None:
        if msg.arbitration_id != self.command_id or msg.is_error_frame:
            return
        signals, counter, crc_ok = self.codec.unpack(msg.arbitration_id, bytes(msg.data)) or (
            None, 0, False)
        now = self.clock.now()
        with self._lock:
            if signals is None or not crc_ok or not self.check.accept(counter):
                self.rejected += 1
                return
            self.v_cmd = signals["v_cmd"]
            self.w_cmd = signals["w_cmd"]
            self.last_valid_t = now
            self.accepted += 1
            if msg.timestamp:
                self.receipt_latency.append(now - self.clock.epoch_to_sim(msg.timestamp))

    def step(self, t: float) -> None:
        with self._lock:
            linked = self.last_valid_t is not None and t - self.last_valid_t <= LINK_LOSS_S
            v, w = (self.v_cmd, self.w_cmd) if linked else (0.0, 0.0)
            rejected = self.rejected
        self.ctx.bus.put(
            keys.PLANT_CMD, {"t": round(t, 6), "v_cmd": v, "w_cmd": w, "link": linked,
                             "rejected": rejected}
        )
        self._tick += 1
        self.sender.flush(t)
        if self._tick % 2 == 1:
            s = self.state.get()
            names = self.odometry_signals
            values = [s[n] for n in names] if s is not None else [0.0] * len(names)
            self.sender.send("ODOMETRY", self.odometry_id,
                             self.pack_odometry(values, self.odo_counter.next()), t)

    def figures(self) -> dict[str, Any]:
        with self._lock:
            lat = sorted(self.receipt_latency)
        return {"accepted": self.accepted, "rejected": self.rejected,
                "receipt_latency_ms": percentiles_ms(lat)}


class CanMonitorNode(CanNode):
    """Listens to every frame on the interface, decodes it and publishes it on the bus.

    Frames are timestamped by the receiving socket; a listener thread only
    queues them, the step publishes them in order.
    """

    name = "can_monitor"
    period = 0.01

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        self.codec = WheelchairCan()
        # Bus key of each (id, error frame?) seen so far.
        self._keys: dict[tuple[int, bool], str] = {}
        self.frames: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self.open_bus(ctx)
        log_path = ctx.run_dir / "can.log"
        self.log_writer = can.CanutilsLogWriter(str(log_path), channel=ctx.can_channel)
        # A flooded bus: only what the budget admits is queued and logged (can_load.py).
        self.budget = FrameBudget()
        self.listeners: list[can.Listener] = [
            _BudgetListener(self.budget, [_QueueListener(self.frames), self.log_writer])]
        self.clock = ctx.clock
        self.listen(self.listeners)

    #: Frames published per step at most (a 500 kbit/s bus carries ~45 in 10 ms); the rest wait.
    PUBLISH_PER_STEP = 60

    def step(self, t: float) -> None:
        frames, put, key_of = self.frames, self.ctx.bus.put, self._keys
        for _ in range(self.PUBLISH_PER_STEP):
            if frames.empty():
                break
            msg = frames.get()
            kind = (msg.arbitration_id, msg.is_error_frame)
            key = key_of.get(kind)
            if key is None:
                key = key_of[kind] = keys.CAN_FRAME.format(name=self._name(msg))
            put(key, self._sample(msg))

    def _name(self, msg: can.Message) -> str:
        if msg.is_error_frame:
            return "ERROR"
        name = self.codec.name_of(msg.arbitration_id)
        return name if name is not None else f"0x{msg.arbitration_id:03X}"

    def _sample(self, msg: can.Message) -> dict[str, Any]:
        data = bytes(msg.data)
        sample: dict[str, Any] = {
            "t": round(self.clock.epoch_to_sim(msg.timestamp), 6),
            "id": msg.arbitration_id,
            "data": data.hex(),
        }
        fields = self.codec.unpack(msg.arbitration_id, data)
        if fields is not None:
            sample["signals"], sample["counter"], sample["crc_ok"] = fields
        return sample

    def on_close(self) -> None:
        while not self.frames.empty():  # what arrived since the last step
            self.step(0.0)
        self.log_writer.stop()

    def figures(self) -> dict[str, Any]:
        budget = getattr(self, "budget", None)
        return budget.figures() if budget is not None else {}

    def verdicts(self) -> list:
        """A failing can_babble verdict when the DUT flooded the bus; a failing bench_can
        verdict when the bench lost its CAN bus mid-run."""
        from hilbench.oracles import Verdict

        budget = getattr(self, "budget", None)
        if budget is None:
            return []
        out = []
        v = budget.babble_verdict(self.ctx.faults.describe())
        if v is not None:
            out.append(v)
        error = self.listeners[0].error if self.listeners else None
        if error is not None:
            at = self.clock.epoch_to_sim(error[0])
            out.append(Verdict("bench_can", False,
                               f"BENCH_FAULT: the bench lost its CAN bus at t={at:.2f} s "
                               f"({error[1]}); what follows is no evidence about the DUT",
                               {"t": round(at, 3), "error": error[1]}))
        return out


def percentiles_ms(values: list[float]) -> dict[str, float] | None:
    """p50/p99/max of a list of seconds, in milliseconds (None when empty)."""
    if not values:
        return None
    v = sorted(values)

    def pick(q: float) -> float:
        return round(v[min(len(v) - 1, int(q * len(v)))] * 1e3, 4)

    return {"p50": pick(0.5), "p99": pick(0.99), "max": round(v[-1] * 1e3, 4), "n": len(v)}


class BusLostListener(can.Listener):
    """Takes a receive error of a lost bus (no thread traceback) and slows the retries."""

    #: After a receive error (the bus gone) the receiving thread retries this often.
    ERROR_RETRY_S = 0.1

    def __init__(self) -> None:
        self.error: tuple[float, str] | None = None  # (wall time, what) of the first error

    def on_message_received(self, msg: can.Message) -> None:
        pass

    def on_error(self, exc: Exception) -> None:
        if self.error is None:
            self.error = (time.time(), str(exc))
        time.sleep(self.ERROR_RETRY_S)


class _BudgetListener(BusLostListener):
    """Counts every frame; hands on only those the frame budget admits."""

    #: In a listener thread (real time), after this many frames beyond the budget the
    #: thread pauses THROTTLE_S, so that a flood is dropped by the socket's queue, not by
    #: the bench's Python holding the interpreter lock the stepping thread needs.
    THROTTLE_EVERY = 64
    THROTTLE_S = 0.002

    def __init__(self, budget: FrameBudget, listeners: list[Any]) -> None:
        super().__init__()  # a lost bus: kept for the run's bench_can verdict
        self.budget = budget
        self.calls = [h.on_message_received for h in listeners]

    def on_message_received(self, msg: can.Message) -> None:
        if self.budget.admit(msg.arbitration_id, msg.timestamp, msg.is_error_frame):
            for call in self.calls:
                call(msg)
        elif (self.budget.dropped % self.THROTTLE_EVERY == 0
              and threading.current_thread() is not threading.main_thread()):
            time.sleep(self.THROTTLE_S)  # never in lockstep: its drains run in the main thread


class _QueueListener(can.Listener):
    def __init__(self, q: queue.SimpleQueue[can.Message]) -> None:
        self.q = q

    def on_message_received(self, msg: can.Message) -> None:
        self.q.put(msg)
