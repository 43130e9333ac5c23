"""The fault node on its own: extra CAN frames, world changes and events.

Uses python-can's in-process 'virtual' bus, so it needs no SocketCAN at all."""

from __future__ import annotations

import time
import uuid
from pathlib import Path

import can
import zenoh
from support import REPO_ROOT

from hilbench.bus import RunBus, zenoh_config
from hilbench.drivers import Limits
from hilbench.faults.injector import CAN_ERR_BUSOFF, CAN_ERR_RESTARTED, make_channels
from hilbench.nodes.base import RunContext
from hilbench.nodes.fault_node import FAULT_EVENT, FaultNode
from hilbench.scenario import load_scenario
from hilbench.world.geometry import World

REPO = REPO_ROOT


class VirtualCan:
    """What the nodes use of hilbench.vcan.backend's CanSetup, on python-can's virtual bus."""

    def __init__(self) -> None:
        self.channel = f"faults-{uuid.uuid4().hex[:8]}"

    def bus(self, channel: str, **kwargs) -> can.BusABC:
        return can.Bus(interface="virtual", channel=self.channel, **kwargs)


def test_fault_node_sends_extra_frames_places_obstacles_and_reports(tmp_path: Path) -> None:
    faults = make_channels([
        {"kind": "can_bus_off", "target": "bus", "start": 0.1, "duration": 0.2},
        {"kind": "can_babble", "target": "bus", "start": 0.0, "duration": 0.5, "id": 5,
         "rate": 1000},
        {"kind": "world_popup", "target": "world", "start": 0.2, "ahead": 1.0},
    ], seed=0)
    setup = VirtualCan()
    listener = setup.bus("x")
    world = World()
    with zenoh.open(zenoh_config()) as session:
        bus = RunBus(session, f"hil/{uuid.uuid4().hex[:8]}")
        events = bus.queue(FAULT_EVENT)
        ctx = RunContext(bus=bus, run_dir=tmp_path, seed=0, can=setup, faults=faults,
                         scenario=load_scenario(REPO / "src/hilbench/scenarios/safety/ahead.toml"),
                         world=world, limits=Limits(v_max=0.54, w_max=1.0))
        node = FaultNode()
        node.start(ctx)
        bus.put("plant/state", {"t": 0.0, "x": 1.0, "y": 2.0, "heading": 0.0, "v": 0.4,
                                "w": 0.0})
        time.sleep(0.2)  # let Zenoh hand the state to the node
        for k in range(61):
            node.step(k * 0.01)
        frames = []
        while (msg := listener.recv(timeout=0.2)) is not None:
            frames.append(msg)
        figures = node.figures()
        node.stop()
        time.sleep(0.2)
        got = []
        while not events.empty():
            got.append(events.get()[1])
        bus.close()
    listener.shutdown()
    errors = [m.arbitration_id for m in frames if m.is_error_frame]
    assert errors == [CAN_ERR_BUSOFF, CAN_ERR_RESTARTED]
    babble = [m for m in frames if not m.is_error_frame]
    assert 480 <= len(babble) <= 510 and {m.arbitration_id for m in babble} == {5}
    assert figures["extra_frames_sent"] == len(frames)
    (obstacle,) = world.obstacles
    assert (obstacle.x, obstacle.y) == (1.0 + 0.55 + 1.0 + 0.25, 2.0)
    kinds = [(e["event"], e.get("kind")) for e in got]
    assert kinds[0] == ("timeline", None) and len(got[0]["faults"]) == 3
    assert ("on", "can_bus_off") in kinds and ("off", "can_bus_off") in kinds
    assert ("placed", "world_popup") in kinds
    assert any(e["event"] == "effects" and e["counts"][1] > 0 for e in got)
