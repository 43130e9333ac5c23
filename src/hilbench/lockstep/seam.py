"""What the runner calls in lockstep mode: set up the clock and the bus, wire the nodes."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any

import zenoh

from hilbench.errors import BadInput
from hilbench.lockstep.bus import LockstepBus
from hilbench.lockstep.clock import LockstepClock, drain_on_virtual_time, library_path
from hilbench.nodes.simavr_ring import is_simavr_spec

CLOCKS = ("realtime", "lockstep")


def check_options(clock: str, remote_nodes: Sequence[str], ultrasonic: str,
                  controller: str | None, can_backend: str = "userspace") -> None:
    """BadInput when the run's options cannot go with `clock`."""
    if clock not in CLOCKS:
        raise BadInput(f"--clock {clock!r}: use realtime or lockstep")
    if clock != "lockstep":
        return
    if can_backend == "kernel":
        # Quiescence means every frame sent has been taken by its readers. The hub can
        # answer that; the kernel cannot: the DUT's frames sit in socket queues of its
        # own that no other process can inspect, so no wait would be provably long
        # enough, and a guessed one gives recordings that differ run to run.
        raise BadInput("--clock lockstep runs on the userspace CAN only: the kernel cannot "
                       "say when the DUT's frames have all been taken, so virtual time could "
                       "not be exact; use --can-backend userspace (or auto) with lockstep, or "
                       "--clock realtime on the kernel")
    if remote_nodes:
        raise BadInput("--clock lockstep: --remote-node is not supported (a node in another "
                       "process steps on its own time); use --clock realtime")
    if ultrasonic != "emulated" and not is_simavr_spec(ultrasonic):
        raise BadInput(f"--clock lockstep: --ultrasonic {ultrasonic} is real hardware on real "
                       "time; use --ultrasonic emulated or simavr, or --clock realtime")
    if controller is None:
        raise BadInput("--clock lockstep: an external DUT runs on real time; use --clock realtime")
    try:
        library_path()
    except RuntimeError as exc:
        raise BadInput(f"--clock lockstep: {exc}") from None


def open_lockstep(stack: contextlib.ExitStack, can_setup: Any, session: zenoh.Session,
                  prefix: str, publish: bool) -> tuple[LockstepClock, LockstepBus]:
    """The run's virtual clock (page in the CAN namespace dir) and its synchronous bus."""
    namespace = can_setup.namespace
    if namespace is None:  # check_options refused the kernel already
        raise BadInput("--clock lockstep runs on the userspace CAN only (--can-backend "
                       "userspace)")
    clock = LockstepClock(namespace.directory / "lockstep")
    stack.callback(clock.close)
    clock.attach_hub(namespace.directory, namespace.local_hub)
    bus = LockstepBus(session, prefix, publish=publish)
    return clock, bus


def wire_serial(clock: LockstepClock, nodes: Sequence[Any], slave_fd: int) -> None:
    """Count the emulated ultrasonic's pty bytes and the nodes' CAN sends in quiescence;
    drain the send-only buses."""
    for node in nodes:
        if getattr(node, "writes_pty", False):
            clock.attach_serial(slave_fd, lambda n=node: n.bytes_written)
        can_bus = getattr(node, "can_bus", None)
        if can_bus is not None:
            clock.count_sends(can_bus)
            if not clock.listens_to(can_bus):
                # A send-only bus still receives error frames (python-can asks for all of
                # them); unread, they would fill its queue. Real time drops them too.
                clock.add_drain(lambda b=can_bus: drain_on_virtual_time(b, clock, []),
                                can_bus.fileno())
