"""Asks the userspace CAN hub whether any frame is in flight (HV_OP_QUIET, hub.c)."""

from __future__ import annotations

import errno
import socket
import time
from pathlib import Path

from hilbench.lockstep.spin import Spin
from hilbench.vcan import protocol

OP_QUIET = 13  # HV_OP_QUIET in hilvcan_proto.h
OP_QUIET_SETTLED = 14  # HV_OP_QUIET_SETTLED
#: How long an ask spins for the reply before sleeping on it. The hub stays hot while a
#: runner is attached (hub.c), so the reply comes in microseconds; sleeping for it would
#: cost a vCPU wake-up (~40 us on a VM), most of an ask. No spinning on a contended
#: machine (src/hilbench/lockstep/spin.py).
SPIN_S = 0.0005


class HubQuiet:
    """A kept-open connection to one namespace's hub for quiescence asks."""

    def __init__(self, directory: Path, spin: Spin | None = None) -> None:
        self.sock = protocol.connect(directory)
        self.spin = spin if spin is not None else Spin()
        self._ask = protocol.HDR.pack(protocol.MAGIC, OP_QUIET)
        self._ask_settled = protocol.HDR.pack(protocol.MAGIC, OP_QUIET_SETTLED)
        self.asks = 0

    def busy(self) -> int:
        """How many hub connections have a frame queued either way (0: nothing in flight)."""
        return self._asked(self._ask)

    def settled_busy(self) -> int:
        """Like `busy`, answered once the hub has routed all it could read, and not counting
        frames queued to this process's own sockets (drain them after a 0)."""
        return self._asked(self._ask_settled)

    def _asked(self, ask: bytes) -> int:
        self.asks += 1
        self.sock.send(ask)
        data = self._reply()
        magic, op, err, busy, *_ = protocol.REPLY.unpack_from(data)
        if magic != protocol.MAGIC or op != protocol.OP_REPLY:
            raise protocol.HubError(errno.EPROTO, "malformed quiet reply from hilvcan hub")
        if err not in (0, errno.EBUSY):
            raise protocol.HubError(err, "hilvcan hub refused the quiet ask (an old hub?)")
        return busy if err else 0

    def _reply(self) -> bytes:
        spin = self.spin
        end = time.perf_counter() + SPIN_S
        while spin.hot() and time.perf_counter() < end:
            try:
                data = self.sock.recv(4096, socket.MSG_DONTWAIT)
            except BlockingIOError:
                if not spin.yield_core():
                    break  # a contended machine: sleep on the reply instead
                continue
            if not data:
                raise protocol.HubError(errno.ENODEV, "hilvcan hub closed the connection")
            return data
        return protocol.recv_reply(self.sock)

    def close(self) -> None:
        self.sock.close()
