"""The shared time page, mirrored from hiltime_page.h (keep the two in step)."""

from __future__ import annotations

import mmap
import os
import struct
from pathlib import Path
from typing import NamedTuple

MAGIC = 0x4D544C48  # "HLTM"
VERSION = 2
NO_DEADLINE = 2**63 - 1
SIZE = 240
NOTE_LEN = 160

STATE_NONE, STATE_RUNNING, STATE_BLOCKED, STATE_EXITED = 0, 1, 2, 3
STATE_NAMES = {0: "not attached", 1: "running", 2: "blocked", 3: "exited"}

_HEAD = struct.Struct("<IIqqq")  # magic, version, vnow, epoch, mono0
_VNOW = struct.Struct("<q")
_DUT = struct.Struct("<iIQqQQII")  # pid state seq deadline serial_rx waits escapes watch_serial
_DUT_OFFSET = 32
_NOTE_OFFSET = 80


class DutView(NamedTuple):
    """One consistent-enough read of the preload's side of the page."""

    pid: int
    state: int
    seq: int
    deadline_ns: int
    serial_rx: int
    waits: int
    escapes: int
    watch_serial: int  # the DUT's current wait watches its serial port


class TimePage:
    """The runner's handle on the page file: it writes virtual time, reads the DUT's state."""

    def __init__(self, path: Path, epoch_ns: int, mono0_ns: int) -> None:
        self.path = path
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o600)
        try:
            os.ftruncate(fd, SIZE)
            self._map = mmap.mmap(fd, SIZE, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
        finally:
            os.close(fd)
        _HEAD.pack_into(self._map, 0, MAGIC, VERSION, 0, epoch_ns, mono0_ns)

    def set_vnow(self, ns: int) -> None:
        """Publish virtual time (only ever while the DUT is blocked)."""
        _VNOW.pack_into(self._map, 8, ns)

    @property
    def vnow_ns(self) -> int:
        return _VNOW.unpack_from(self._map, 8)[0]

    def dut(self) -> DutView:
        """The preload's fields, state and deadline from the same moment (seq is a
        seqlock: odd while the preload changes them)."""
        while True:
            before = self.seq()
            view = DutView._make(_DUT.unpack_from(self._map, _DUT_OFFSET))
            if before % 2 == 0 and view.seq == before and self.seq() == before:
                return view

    def state(self) -> int:
        """The preload's state alone (cheaper than `dut()` in a spin)."""
        return struct.unpack_from("<I", self._map, _DUT_OFFSET + 4)[0]

    def seq(self) -> int:
        return struct.unpack_from("<Q", self._map, _DUT_OFFSET + 8)[0]

    def note(self) -> str:
        """The preload's description of its first escape ('' when none)."""
        raw = self._map[_NOTE_OFFSET:_NOTE_OFFSET + NOTE_LEN]
        return raw.split(b"\0", 1)[0].decode("utf-8", "replace")

    def close(self) -> None:
        self._map.close()
