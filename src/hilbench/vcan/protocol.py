"""The hub's wire protocol, mirrored from hilvcan_proto.h (keep the two in step).

Every request is one AF_UNIX SOCK_SEQPACKET packet on a fresh connection to
``<namespace>/hub.sock``; the hub answers with one packet. A connection whose
first packet is a BIND becomes a CAN socket instead (see pycan.py).
"""

from __future__ import annotations

import errno
import os
import select
import socket
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MAGIC = 0x33435648  # "HVC3", as HV_MAGIC in hilvcan_proto.h
SOCK_NAME = "hub.sock"
PID_NAME = "hub.pid"
DIR_ENV = "HILVCAN_DIR"
DEFAULT_BITRATE = 500_000
MAX_FILTERS = 512

OP_BIND = 1
OP_SETOPT = 2
OP_LIST = 3
OP_UP = 4
OP_DOWN = 5
OP_SHUTDOWN = 6
OP_INJECT = 7
OP_GONE = 9
OP_DESCRIBE = 10
OP_REPLY = 100

OPT_LOOPBACK = 0x1
OPT_RECV_OWN = 0x2
OPT_FD_FRAMES = 0x4
OPT_JOIN_FILTERS = 0x8

CAN_MTU = 16
CANFD_MTU = 72
SO_SNDBUFFORCE = 32

HDR = struct.Struct("<II")
SOCKOPTS = struct.Struct("<IIII")
BIND_REQ = struct.Struct("<IIiIQ" + "IIII")
SETOPT_REQ = struct.Struct("<IIQ" + "IIII")
REPLY = struct.Struct("<IIiiIIQ")
IFACE_REQ = struct.Struct("<II16sII")
INJECT_REQ = struct.Struct("<IIiI")
IFACE_INFO = struct.Struct("<16siIII7Q")
SENDTO_HDR = struct.Struct("<iI")
RX_TRAILER = struct.Struct("<QiIII")
CAN_FILTER = struct.Struct("<II")

# Hub requests never legitimately take this long; a hub that does is treated as gone.
REQUEST_TIMEOUT_S = 3.0

#: Hubs this process runs itself (hilbench.vcan.inproc): they answer only when turned, so
#: every wait for a reply turns them.
LOCAL_HUBS: list[Any] = []


class HubError(OSError):
    """The hub refused a request or is not there; errno says which."""


@dataclass(frozen=True)
class InterfaceInfo:
    """One interface as the hub reports it."""

    name: str
    ifindex: int
    mtu: int
    bitrate: int
    clients: int
    frames: int
    bits: int
    drops: int
    recent_bits: int
    window_s: float
    peak_bits: int = 0
    bucket_s: float = 0.1

    @property
    def fd_capable(self) -> bool:
        """True when the interface carries CAN FD frames (MTU 72)."""
        return self.mtu == CANFD_MTU

    @property
    def peak_load(self) -> float:
        """Highest load over any one bucket (100 ms) since the interface came up."""
        if self.bucket_s <= 0 or self.bitrate <= 0:
            return 0.0
        return self.peak_bits / (self.bitrate * self.bucket_s)

    @property
    def load(self) -> float:
        """Share of the bitrate used over the hub's load window, 0..1 (can exceed 1)."""
        if self.window_s <= 0 or self.bitrate <= 0:
            return 0.0
        return self.recent_bits / (self.bitrate * self.window_s)


def default_directory() -> Path:
    """The namespace directory: $HILVCAN_DIR, else /tmp/hilvcan-$UID/default."""
    env = os.environ.get(DIR_ENV)
    if env:
        return Path(env)
    return Path(f"/tmp/hilvcan-{os.getuid()}/default")


def socket_path(directory: Path) -> str:
    """Path of the hub's listening socket, checked against the unix socket limit."""
    path = str(Path(directory) / SOCK_NAME)
    if len(path.encode()) >= 108:
        raise ValueError(
            f"namespace directory {directory} is too long for a unix socket path "
            f"({len(path)} >= 108 bytes); use a shorter --dir"
        )
    return path


def connect(directory: Path) -> socket.socket:
    """Open a connection to the namespace's hub; HubError(ENODEV) when there is none."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        sock.connect(socket_path(directory))
    except (FileNotFoundError, ConnectionRefusedError) as exc:
        sock.close()
        raise HubError(errno.ENODEV, f"no hilvcan hub running in {directory}") from exc
    except OSError:
        sock.close()
        raise
    return sock


def grow_send_buffer(sock: socket.socket, size: int = 4 << 20) -> None:
    """Let bursts queue for the hub instead of making the socket look full."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_SNDBUFFORCE, size)
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, size)


def recv_reply(sock: socket.socket, size: int = 65536, timeout: float = REQUEST_TIMEOUT_S) -> bytes:
    """Read one reply packet, failing rather than hanging on a stuck hub."""
    if LOCAL_HUBS:
        _turn_local_hubs(sock, timeout)
    else:
        ready, _, _ = select.select([sock], [], [], timeout)
        if not ready:
            raise HubError(errno.ETIMEDOUT, "hilvcan hub did not answer")
    data = sock.recv(size)
    if not data:
        raise HubError(errno.ENODEV, "hilvcan hub closed the connection")
    return data


def _turn_local_hubs(sock: socket.socket, timeout: float) -> None:
    """Turn this process's own hubs until `sock` has its reply (or `timeout` passes)."""
    deadline = time.monotonic() + timeout
    while True:
        for hub in LOCAL_HUBS:
            hub.pump()
        left = deadline - time.monotonic()
        ready, _, _ = select.select([sock, *LOCAL_HUBS], [], [], max(0.0, left))
        if sock in ready:
            return
        if left <= 0:
            raise HubError(errno.ETIMEDOUT, "hilvcan hub did not answer")


def request(directory: Path, payload: bytes) -> bytes:
    """Send one request and return the raw reply; raises HubError if the hub refuses."""
    with connect(directory) as sock:
        sock.sendall(payload)
        data = recv_reply(sock)
    if len(data) < REPLY.size:
        raise HubError(errno.EPROTO, f"short reply from hilvcan hub ({len(data)} bytes)")
    magic, op, err, *_ = REPLY.unpack_from(data)
    if magic != MAGIC or op != OP_REPLY:
        raise HubError(errno.EPROTO, "malformed reply from hilvcan hub")
    if err:
        raise HubError(err, os.strerror(err))
    return data


def hub_running(directory: Path) -> bool:
    """True when a hub answers in `directory`."""
    try:
        list_interfaces(directory)
    except (OSError, ValueError):
        return False
    return True


def list_interfaces(directory: Path) -> list[InterfaceInfo]:
    """Interfaces of the namespace's hub, with their counters."""
    data = request(directory, HDR.pack(MAGIC, OP_LIST))
    count = REPLY.unpack_from(data)[3]
    out = []
    for i in range(count):
        (name, ifindex, mtu, bitrate, clients, frames, bits, drops, recent, window_ns,
         peak, bucket_ns) = IFACE_INFO.unpack_from(data, REPLY.size + i * IFACE_INFO.size)
        out.append(
            InterfaceInfo(
                name=name.rstrip(b"\0").decode(),
                ifindex=ifindex,
                mtu=mtu,
                bitrate=bitrate,
                clients=clients,
                frames=frames,
                bits=bits,
                drops=drops,
                recent_bits=recent,
                window_s=window_ns / 1e9,
                peak_bits=peak,
                bucket_s=bucket_ns / 1e9,
            )
        )
    return out


def check_ifname(name: str) -> bytes:
    """Validate an interface name as the kernel would (1..15 printable bytes)."""
    raw = name.encode()
    if not 0 < len(raw) < 16 or any(c <= 32 or c > 126 or c in b"/:" for c in raw):
        raise ValueError(
            f"interface name {name!r} is invalid: use 1-15 printable characters "
            "without spaces, '/' or ':' (e.g. vcan0)"
        )
    return raw


def iface_up(directory: Path, name: str, fd: bool = True, bitrate: int = 0) -> int:
    """Create interface `name` (idempotent) and return its ifindex."""
    raw = check_ifname(name)
    mtu = CANFD_MTU if fd else CAN_MTU
    data = request(directory, IFACE_REQ.pack(MAGIC, OP_UP, raw, mtu, bitrate))
    return REPLY.unpack_from(data)[3]


def iface_down(directory: Path, name: str) -> None:
    """Remove interface `name`; sockets bound to it see ENODEV."""
    request(directory, IFACE_REQ.pack(MAGIC, OP_DOWN, check_ifname(name), 0, 0))


def shutdown_hub(directory: Path) -> None:
    """Ask the hub to exit."""
    request(directory, HDR.pack(MAGIC, OP_SHUTDOWN))


def inject(directory: Path, ifindex: int, frame: bytes) -> None:
    """Put a frame on an interface as if from the wire (no local sender)."""
    request(directory, INJECT_REQ.pack(MAGIC, OP_INJECT, ifindex, 0) + frame)


def pack_sockopts(flags: int, err_mask: int, filters: list[tuple[int, int]]) -> bytes:
    """Options block plus filters, as BIND and SETOPT carry them."""
    if len(filters) > MAX_FILTERS:
        raise ValueError(f"can_filters: at most {MAX_FILTERS} filters, got {len(filters)}")
    body = b"".join(CAN_FILTER.pack(i & 0xFFFFFFFF, m & 0xFFFFFFFF) for i, m in filters)
    return SOCKOPTS.pack(flags, err_mask, len(filters), 0) + body
