"""The hub inside a lockstep runner's process (build/libhilvcanhub.so, hub.c with HV_INPROC).

A lockstep run hands work between the bench, the hub and the DUT thousands of times a
second. As a process of its own the hub had to spin a core to answer within microseconds
(waking a sleeping vCPU costs ~40 us here), and every settle asked it over a socket. Here
it has no thread at all: the process that opened it turns it, by `pump()`, wherever it
would wait for the hub -- after each frame it sends, in each settle, while it waits for a
reply (`protocol.recv_reply` turns every hub of this process). Other processes (the DUT)
reach it through its socket exactly as they reach a hub process.
"""

from __future__ import annotations

import ctypes
import os
import struct
from pathlib import Path

from hilbench.vcan import protocol
from hilbench.vcan.hubproc import BUILD_DIR, VcanError, ensure_built

LIBRARY = BUILD_DIR / "libhilvcanhub.so"


#: What one `take` call moves at most (a settle's frames fit many times over).
TAKE_BYTES = 1 << 18
#: A kept datagram's length prefix, and the biggest datagram (CAN FD and the trailer).
_LEN = struct.Struct("=I")
_BIGGEST = 4 + protocol.CANFD_MTU + protocol.RX_TRAILER.size

_loaded: ctypes.CDLL | None = None


def load_library() -> ctypes.CDLL:
    """libhilvcanhub.so, loaded once per process (a campaign's fork server loads it for
    every run it forks)."""
    global _loaded
    if _loaded is None:
        _loaded = _library()
    return _loaded


def _library() -> ctypes.CDLL:
    ensure_built()
    if not LIBRARY.exists():
        raise VcanError(f"{LIBRARY} is missing: build it with `make -C {BUILD_DIR.parent}`")
    lib = ctypes.CDLL(str(LIBRARY))
    lib.hv_inproc_open.argtypes = [ctypes.c_char_p, ctypes.c_uint32, ctypes.c_char_p,
                                   ctypes.c_size_t]
    for name in ("hv_inproc_fd", "hv_inproc_pump", "hv_inproc_settled_busy"):
        getattr(lib, name).argtypes = []
        getattr(lib, name).restype = ctypes.c_int32
    lib.hv_inproc_send.argtypes = [ctypes.c_uint64, ctypes.c_char_p, ctypes.c_size_t]
    lib.hv_inproc_send.restype = ctypes.c_int32
    lib.hv_inproc_keep.argtypes = [ctypes.c_uint64]
    lib.hv_inproc_keep.restype = ctypes.c_int32
    lib.hv_inproc_take.argtypes = [ctypes.c_uint64, ctypes.c_void_p, ctypes.c_size_t]
    lib.hv_inproc_take.restype = ctypes.c_int32
    lib.hv_inproc_kept.argtypes = []
    lib.hv_inproc_kept.restype = ctypes.c_uint32
    lib.hv_inproc_close.restype = None
    return lib


class InProcessHub:
    """The hub of `directory`, run by this process (one at a time: the hub's state is the
    library's). `close()` is idempotent."""

    def __init__(self, directory: Path, bitrate: int = protocol.DEFAULT_BITRATE) -> None:
        lib = self._lib = load_library()
        protocol.socket_path(directory)  # a path too long for a unix socket: a clear error
        why = ctypes.create_string_buffer(512)
        err = lib.hv_inproc_open(os.fsencode(directory), bitrate, why, len(why))
        if err:
            raise VcanError(f"the in-process hub for {directory} did not open: "
                            f"{why.value.decode(errors='replace')}: {os.strerror(err)}")
        self.directory = Path(directory)
        self._fd = lib.hv_inproc_fd()
        self.pump = lib.hv_inproc_pump  # bound once: the hot path calls it per frame
        self._settled_busy = lib.hv_inproc_settled_busy
        self._send = lib.hv_inproc_send
        self._take = lib.hv_inproc_take
        #: Frames kept for this process's buses and not taken yet (0: no bus need ask).
        self.kept = lib.hv_inproc_kept
        self._take_buf = ctypes.create_string_buffer(TAKE_BYTES)
        self._open = True
        protocol.LOCAL_HUBS.append(self)

    def fileno(self) -> int:
        """Readable when the hub has work (an epoll descriptor): wait on it, then pump."""
        return self._fd

    def send_as(self, token: int, datagram: bytes) -> None:
        """Route `datagram` as the bus bound with `token` sending it on its socket would,
        without the socket: the hub reads nothing, and the frame is routed now."""
        err = self._send(token, datagram, len(datagram))
        if err:
            raise protocol.HubError(-err, f"in-process hub: {os.strerror(-err)}")

    def keep_for(self, token: int) -> None:
        """From now on keep the frames routed to the bus bound with `token` for `take`,
        instead of sending them to its socket (what the socket holds already stays)."""
        err = self._lib.hv_inproc_keep(token)
        if err:
            raise protocol.HubError(-err, f"in-process hub: {os.strerror(-err)}")

    def take(self, token: int) -> list[bytes]:
        """The datagrams kept for `token` (as its socket would have delivered them), oldest
        first; [] when there are none."""
        out: list[bytes] = []
        while True:
            got = self._take(token, self._take_buf, TAKE_BYTES)
            if got < 0:
                raise protocol.HubError(-got, f"in-process hub: {os.strerror(-got)}")
            if got == 0:
                return out
            raw = ctypes.string_at(self._take_buf, got)
            at = 0
            while at < got:
                (size,) = _LEN.unpack_from(raw, at)
                out.append(raw[at + 4:at + 4 + size])
                at += 4 + size
            if got < TAKE_BYTES - _BIGGEST:
                return out  # it all fitted: nothing is left

    def settled_busy(self) -> int:
        """Connections with a frame in flight once everything readable has been routed, not
        counting frames queued to this process's own sockets (as HV_OP_QUIET_SETTLED)."""
        busy = self._settled_busy()
        if busy < 0:
            raise protocol.HubError(-busy, f"in-process hub: {os.strerror(-busy)}")
        return busy

    def close(self) -> None:
        """Close every connection (the DUT's see the hub go) and remove the socket."""
        if not self._open:
            return
        self._open = False
        if self in protocol.LOCAL_HUBS:
            protocol.LOCAL_HUBS.remove(self)
        self._lib.hv_inproc_close()
