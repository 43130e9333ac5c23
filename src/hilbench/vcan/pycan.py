"""python-can interface ``hilvcan``: a bus on the userspace SocketCAN hub, no preload needed.

    bus = can.Bus(interface="hilvcan", channel="vcan0", namespace="/tmp/ns")

The bus talks the hub's protocol directly, so it sees exactly what kernel
CAN_RAW sockets on the same interface see: filters are applied in the hub,
``receive_own_messages`` and ``local_loopback`` behave as CAN_RAW_RECV_OWN_MSGS
and CAN_RAW_LOOPBACK, and ``fd=True`` enables CAN FD frames. ``channel="any"``
(or ``""``) receives from every interface; sending then needs ``msg.channel``.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import socket
import struct
import time
from pathlib import Path
from typing import Any

import can
from can.interfaces.socketcan.constants import CAN_EFF_FLAG, CAN_ERR_FLAG
from can.interfaces.socketcan.socketcan import build_can_frame, dissect_can_frame
from can.interfaces.socketcan.utils import pack_filters

from hilbench.vcan import protocol

_BIND_HEAD = struct.Struct("<IIiIQ")
_SETOPT_HEAD = struct.Struct("<IIQ")
#: struct can_frame's header as python-can packs it: can_id, len, flags, pad, len8_dlc.
_CLASSIC_HEAD = struct.Struct("=IBB1xB")
MSG_CONFIRM = 0x800
CANFD_BRS = 0x01
CANFD_ESI = 0x02
ANY_CHANNELS = ("", "any")
#: The largest datagram the hub delivers: a CAN FD frame and the receive trailer.
_RX_SIZE = protocol.CANFD_MTU + protocol.RX_TRAILER.size
#: A classic frame as the hub delivers it (can_id, len, len8_dlc; the trailer's timestamp,
#: ifindex and flags): CAN_MTU bytes, then RX_TRAILER.
_CLASSIC_RX = struct.Struct("=IB2xB8xQiI8x")
assert _CLASSIC_RX.size == protocol.CAN_MTU + protocol.RX_TRAILER.size
_new_message = can.Message.__new__
CAN_ERR_MASK = 0x1FFFFFFF


def frame_bytes(msg: can.Message) -> bytes:
    """`build_can_frame(msg)`: the same bytes, without its per-frame logging calls for the
    common classic data frame."""
    if msg.is_fd or msg.is_remote_frame or msg.is_error_frame:
        return build_can_frame(msg)
    data = bytes(msg.data)
    flags = (CANFD_BRS if msg.bitrate_switch else 0) | (CANFD_ESI if msg.error_state_indicator
                                                        else 0)
    can_id = msg.arbitration_id | (CAN_EFF_FLAG if msg.is_extended_id else 0)
    return _CLASSIC_HEAD.pack(can_id, len(data), flags, msg.dlc) + data.ljust(8, b"\0")


def _local_hub(directory: Path) -> Any:
    """The hub of `directory` if this process runs it (an InProcessHub), else None."""
    for hub in protocol.LOCAL_HUBS:
        with contextlib.suppress(OSError):  # a directory gone: not this bus's hub
            if hub.directory == directory or os.path.samefile(hub.directory, directory):
                return hub
    return None


class HilVcanBus(can.BusABC):
    """A CAN bus on a hilvcan namespace (see the module docstring)."""

    def __init__(
        self,
        channel: str = "vcan0",
        can_filters: can.typechecking.CanFilters | None = None,
        receive_own_messages: bool = False,
        local_loopback: bool = True,
        fd: bool = False,
        ignore_rx_error_frames: bool = False,
        namespace: str | Path | None = None,
        **kwargs: Any,
    ) -> None:
        self._directory = Path(namespace) if namespace else protocol.default_directory()
        self.channel = str(channel) if channel is not None else ""
        self.channel_info = f"hilvcan {self.channel or 'any'} in {self._directory}"
        self._fd = bool(fd)
        self._flags = (protocol.OPT_LOOPBACK if local_loopback else 0) | (
            protocol.OPT_RECV_OWN if receive_own_messages else 0
        ) | (protocol.OPT_FD_FRAMES if fd else 0)
        self._err_mask = 0 if ignore_rx_error_frames else CAN_ERR_MASK
        self._filters: list[tuple[int, int]] = [(0, 0)]
        self._names: dict[int, str] = {}
        self._token = 0
        self._mtu = protocol.CANFD_MTU
        self._sock: socket.socket | None = None
        self._can_protocol = can.CanProtocol.CAN_FD if fd else can.CanProtocol.CAN_20
        self._sock = self._open()
        #: The hub when this process runs it (inproc.py): sends are routed by a call then.
        self._local_hub = _local_hub(self._directory)
        #: Datagrams taken from the hub (keep_received) and not yet handed out.
        self._kept: list[bytes] = []
        self._keeping = False
        super().__init__(channel=self.channel, can_filters=can_filters, **kwargs)

    @property
    def routes_in_process(self) -> bool:
        """Whether a send is routed before it returns (the hub runs in this process), so
        nothing is left for the hub to read."""
        return self._local_hub is not None

    # -- connection --

    def _refresh_names(self) -> dict[str, protocol.InterfaceInfo]:
        infos = {i.name: i for i in protocol.list_interfaces(self._directory)}
        self._names = {i.ifindex: i.name for i in infos.values()}
        return infos

    def _open(self) -> socket.socket:
        try:
            infos = self._refresh_names()
        except OSError as exc:
            raise can.CanInitializationError(
                f"hilvcan: no hub in {self._directory} ({exc.strerror}); start one with "
                f"`hilbench vcan up --dir {self._directory} {self.channel or 'vcan0'}`",
                exc.errno,
            ) from exc
        if self.channel in ANY_CHANNELS:
            ifindex = 0
        elif self.channel in infos:
            ifindex = infos[self.channel].ifindex
        else:
            known = ", ".join(sorted(infos)) or "none"
            raise can.CanInitializationError(
                f"hilvcan: channel {self.channel!r} does not exist in {self._directory} "
                f"(interfaces: {known}); create it with `hilbench vcan up {self.channel}`",
                errno.ENODEV,
            )
        sock = protocol.connect(self._directory)
        try:
            protocol.grow_send_buffer(sock)
            sock.sendall(
                _BIND_HEAD.pack(protocol.MAGIC, protocol.OP_BIND, ifindex, 0,
                                os.fstat(sock.fileno()).st_ino)
                + protocol.pack_sockopts(self._flags, self._err_mask, self._filters)
            )
            reply = protocol.recv_reply(sock)
            _, op, err, _, mtu, _, token = protocol.REPLY.unpack_from(reply)
            if op != protocol.OP_REPLY or err:
                raise can.CanInitializationError(
                    f"hilvcan: binding to {self.channel!r} failed: {errno.errorcode.get(err, err)}",
                    err,
                )
        except BaseException:
            sock.close()
            raise
        self._token = token
        self._mtu = mtu
        return sock

    def _push_options(self) -> None:
        if self._sock is None:
            return  # still in __init__: _open() sends the options with the bind
        protocol.request(
            self._directory,
            _SETOPT_HEAD.pack(protocol.MAGIC, protocol.OP_SETOPT, self._token)
            + protocol.pack_sockopts(self._flags, self._err_mask, self._filters),
        )

    def _apply_filters(self, filters: can.typechecking.CanFilters | None) -> None:
        raw = pack_filters(filters)
        words = struct.unpack(f"={len(raw) // 4}I", raw)
        self._filters = list(zip(words[0::2], words[1::2], strict=True))
        self._push_options()
        self._is_filtered = True

    def fileno(self) -> int:
        """The underlying socket, readable when a frame is waiting."""
        if self._sock is None:
            raise can.CanOperationError("hilvcan bus is shut down")
        return self._sock.fileno()

    # -- data --

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        sock = self._sock
        if sock is None:
            raise can.CanOperationError("hilvcan bus is shut down")
        size = _RX_SIZE
        try:
            # A frame already waiting needs no select() (the common case in a busy run).
            data = sock.recv(size, socket.MSG_DONTWAIT)
        except BlockingIOError:
            data = None
        except OSError as exc:
            raise can.CanOperationError(
                f"hilvcan: receive failed: {exc.strerror}", exc.errno
            ) from exc
        if data is None:
            if timeout == 0:
                return None, self._is_filtered
            try:
                ready, _, _ = select.select([sock], [], [], timeout)
            except (OSError, ValueError) as exc:
                raise can.CanOperationError(f"hilvcan: select failed: {exc}") from exc
            if not ready:
                return None, self._is_filtered
            try:
                data = sock.recv(size)
            except OSError as exc:
                raise can.CanOperationError(
                    f"hilvcan: receive failed: {exc.strerror}", exc.errno
                ) from exc
        return self._message_or_raise(data), self._is_filtered

    def _message_or_raise(self, data: bytes) -> can.Message:
        """The frame in `data`, or the error its end-of-stream or gone notice means."""
        if not data:
            raise can.CanOperationError(
                f"hilvcan: interface {self.channel!r} is gone (the hub stopped)", errno.ENODEV
            )
        if len(data) == protocol.HDR.size and protocol.HDR.unpack(data) == (
            protocol.MAGIC, protocol.OP_GONE
        ):
            raise can.CanOperationError(
                f"hilvcan: interface {self.channel!r} is gone (it was removed)", errno.ENODEV
            )
        return self._to_message(data)

    def recv_nowait(self) -> can.Message | None:
        """`recv(timeout=0)` without BusABC's timing loop: the next frame waiting, or None.

        Lockstep drains its sockets with this many times a tick (src/hilbench/lockstep), so
        a classic frame takes a short path: one unpack, and the Message's fields set
        directly (what Message.__init__ would set, a quarter of its cost)."""
        sock = self._sock
        if sock is None:
            raise can.CanOperationError("hilvcan bus is shut down")
        try:
            data = sock.recv(_RX_SIZE, socket.MSG_DONTWAIT)
        except BlockingIOError:
            return None
        except OSError as exc:
            raise can.CanOperationError(
                f"hilvcan: receive failed: {exc.strerror}", exc.errno
            ) from exc
        msg = self._message_of(data)
        if msg is not None and (self._is_filtered or self._matches_filters(msg)):
            return msg
        return None

    def keep_received(self) -> bool:
        """Have the hub keep this bus's frames for `take_received` instead of sending them
        to its socket, so that taking them costs no system call (a lockstep drain at every
        settle); False, and nothing changed, when the hub does not run in this process.
        `recv` no longer sees frames afterwards."""
        if self._local_hub is None or self._sock is None:
            return False
        self._local_hub.keep_for(self._token)
        self._keeping = True
        # What the socket already held is older than anything kept from now on.
        while True:
            try:
                data = self._sock.recv(_RX_SIZE, socket.MSG_DONTWAIT)
            except BlockingIOError:
                break
            self._kept.append(data)
            if not data:
                break  # the hub is gone: take_received says so
        return True

    @property
    def kept_by(self) -> Any:
        """The in-process hub that keeps this bus's frames (`keep_received`), else None."""
        return self._local_hub if self._keeping else None

    @property
    def holds_taken(self) -> bool:
        """Frames taken from the hub and not handed out yet (they come before the hub's)."""
        return bool(self._kept)

    def take_received(self, limit: int) -> list[can.Message]:
        """Up to `limit` of the frames kept for this bus (`keep_received`), oldest first;
        the rest stay for the next call."""
        kept = self._kept
        if len(kept) < limit:
            if self._local_hub is None:
                raise can.CanOperationError("hilvcan bus is shut down")
            try:
                kept += self._local_hub.take(self._token)
            except OSError as exc:
                raise can.CanOperationError(
                    f"hilvcan: interface {self.channel!r} is gone (the hub stopped)",
                    errno.ENODEV) from exc
        if not kept:
            return []
        batch, self._kept = (kept, []) if len(kept) <= limit else (kept[:limit], kept[limit:])
        message_of, filtered = self._message_of, self._is_filtered
        out = []
        for data in batch:
            msg = message_of(data)
            if filtered or self._matches_filters(msg):
                out.append(msg)
        return out

    def _message_of(self, data: bytes) -> can.Message:
        """The frame in a datagram the hub delivered: a classic one by the short path; CAN
        FD, a removed interface or the hub gone by the general one, which says which."""
        if len(data) == _CLASSIC_RX.size:
            return self._classic_message(data)
        return self._message_or_raise(data)

    def _classic_message(self, data: bytes) -> can.Message:
        """`_to_message(data)` for a classic frame (CAN_MTU bytes and the trailer)."""
        can_id, length, len8_dlc, ts_ns, ifindex, flags = _CLASSIC_RX.unpack(data)
        if length > 8:  # not a valid classic frame: dissect_can_frame's rounding decides
            return self._to_message(data)
        name = self._names.get(ifindex)
        if name is None:
            self._refresh_names()
            name = self._names.get(ifindex, str(ifindex))
        extended = bool(can_id & CAN_EFF_FLAG)
        remote = bool(can_id & 0x40000000)
        msg = _new_message(can.Message)
        msg.timestamp = ts_ns / 1e9
        msg.channel = name
        msg.arbitration_id = can_id & (0x1FFFFFFF if extended else 0x7FF)
        msg.is_extended_id = extended
        msg.is_remote_frame = remote
        msg.is_error_frame = bool(can_id & CAN_ERR_FLAG)
        msg.is_fd = msg.bitrate_switch = msg.error_state_indicator = False
        msg.is_rx = not flags & MSG_CONFIRM
        # dissect_can_frame: an 8-byte frame may carry a raw DLC of 9-15 in len8_dlc.
        msg.dlc = len8_dlc if length == 8 and 8 < len8_dlc <= 15 else length
        msg.data = bytearray() if remote else bytearray(data[8:8 + length])
        return msg

    def _to_message(self, data: bytes) -> can.Message:
        frame = data[: -protocol.RX_TRAILER.size]
        ts_ns, ifindex, flags, _drops, _ = protocol.RX_TRAILER.unpack_from(data, len(frame))
        can_id, length, fd_flags, payload = dissect_can_frame(frame)
        name = self._names.get(ifindex)
        if name is None:
            self._refresh_names()
            name = self._names.get(ifindex, str(ifindex))
        extended = bool(can_id & CAN_EFF_FLAG)
        is_fd = len(frame) == protocol.CANFD_MTU
        return can.Message(
            timestamp=ts_ns / 1e9,
            channel=name,
            arbitration_id=can_id & (0x1FFFFFFF if extended else 0x7FF),
            is_extended_id=extended,
            is_remote_frame=bool(can_id & 0x40000000),
            is_error_frame=bool(can_id & CAN_ERR_FLAG),
            is_fd=is_fd,
            bitrate_switch=is_fd and bool(fd_flags & CANFD_BRS),
            error_state_indicator=is_fd and bool(fd_flags & CANFD_ESI),
            # Own echoes are the only frames this socket itself transmitted.
            is_rx=not flags & MSG_CONFIRM,
            dlc=length,
            data=payload,
        )

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Transmit `msg` on the bound channel, or on `msg.channel` if it names another."""
        sock = self._sock
        if sock is None:
            raise can.CanOperationError("hilvcan bus is shut down")
        if msg.is_fd and not self._fd:
            raise can.CanOperationError(
                "hilvcan: CAN FD frame on a bus opened without fd=True", errno.EINVAL
            )
        if msg.is_fd and self._mtu != protocol.CANFD_MTU and self.channel not in ANY_CHANNELS:
            raise can.CanOperationError(
                f"hilvcan: {self.channel} is a classic interface (MTU 16): no CAN FD frames",
                errno.EINVAL,
            )
        if not msg.is_fd and len(msg.data) > 8:
            raise can.CanOperationError(
                f"hilvcan: classic frame with {len(msg.data)} data bytes (max 8)", errno.EINVAL
            )
        frame = frame_bytes(msg)
        target = msg.channel if msg.channel not in (None, "") else self.channel
        if target in ANY_CHANNELS:
            raise can.CanOperationError(
                "hilvcan: bus bound to all channels: set msg.channel to say where to send",
                errno.ENXIO,
            )
        if target != self.channel:
            ifindex = self._ifindex_of(str(target))
            frame = protocol.SENDTO_HDR.pack(ifindex, protocol.MAGIC) + frame
        if self._local_hub is not None:
            try:
                self._local_hub.send_as(self._token, frame)
            except OSError as exc:
                raise can.CanOperationError(f"hilvcan: send failed: {exc.strerror}",
                                            exc.errno) from exc
            return
        try:
            sock.send(frame, socket.MSG_DONTWAIT)  # room in the queue: no select() needed
            return
        except BlockingIOError:
            pass
        except OSError as exc:
            raise can.CanOperationError(f"hilvcan: send failed: {exc.strerror}", exc.errno) from exc
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            _, writable, _ = select.select([], [sock], [], remaining)
            if not writable:
                raise can.CanOperationError("hilvcan: send timed out", errno.ETIMEDOUT)
            try:
                sock.send(frame, socket.MSG_DONTWAIT)
                return
            except BlockingIOError:
                continue
            except OSError as exc:
                raise can.CanOperationError(
                    f"hilvcan: send failed: {exc.strerror}", exc.errno
                ) from exc

    def _ifindex_of(self, name: str) -> int:
        for ifindex, known in self._names.items():
            if known == name:
                return ifindex
        infos = self._refresh_names()
        if name not in infos:
            raise can.CanOperationError(f"hilvcan: no interface {name!r}", errno.ENXIO)
        return infos[name].ifindex

    def shutdown(self) -> None:
        """Close the connection to the hub."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._local_hub = None
        super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[can.typechecking.AutoDetectedConfig]:
        try:
            infos = protocol.list_interfaces(protocol.default_directory())
        except OSError:
            return []
        return [{"interface": "hilvcan", "channel": i.name} for i in infos]
