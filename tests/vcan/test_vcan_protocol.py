"""protocol.py must mirror hilvcan_proto.h: compare struct sizes and constants with the C."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from hilbench.vcan import protocol

HEADER_DIR = Path(protocol.__file__).resolve().parent

PROBE = r"""
#include <stdio.h>
#include <stddef.h>
#include "hilvcan_proto.h"
int main(void) {
    printf("MAGIC %u\n", HV_MAGIC);
    printf("BIND_REQ %zu\n", sizeof(struct hv_bind_req));
    printf("SETOPT_REQ %zu\n", sizeof(struct hv_setopt_req));
    printf("REPLY %zu\n", sizeof(struct hv_reply));
    printf("IFACE_REQ %zu\n", sizeof(struct hv_iface_req));
    printf("INJECT_REQ %zu\n", sizeof(struct hv_inject_req));
    printf("IFACE_INFO %zu\n", sizeof(struct hv_iface_info));
    printf("SENDTO_HDR %zu\n", sizeof(struct hv_sendto_hdr));
    printf("RX_TRAILER %zu\n", sizeof(struct hv_rx_trailer));
    printf("OPT_FD_FRAMES %u\n", HV_OPT_FD_FRAMES);
    printf("OP_INJECT %d\n", HV_OP_INJECT);
    printf("OP_GONE %d\n", HV_OP_GONE);
    return 0;
}
"""


def test_python_mirror_matches_header(tmp_path: Path) -> None:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler to check hilvcan_proto.h against protocol.py")
    src = tmp_path / "probe.c"
    src.write_text(PROBE)
    exe = tmp_path / "probe"
    subprocess.run([cc, "-Wall", "-Werror", "-I", str(HEADER_DIR), "-o", str(exe), str(src)],
                   check=True)
    c = {k: int(v) for k, v in (line.split() for line in subprocess.run(
        [str(exe)], capture_output=True, text=True, check=True).stdout.splitlines())}
    assert c["MAGIC"] == protocol.MAGIC
    assert c["BIND_REQ"] == protocol.BIND_REQ.size
    assert c["SETOPT_REQ"] == protocol.SETOPT_REQ.size
    assert c["REPLY"] == protocol.REPLY.size
    assert c["IFACE_REQ"] == protocol.IFACE_REQ.size
    assert c["INJECT_REQ"] == protocol.INJECT_REQ.size
    assert c["IFACE_INFO"] == protocol.IFACE_INFO.size
    assert c["SENDTO_HDR"] == protocol.SENDTO_HDR.size
    assert c["RX_TRAILER"] == protocol.RX_TRAILER.size
    assert c["OPT_FD_FRAMES"] == protocol.OPT_FD_FRAMES
    assert c["OP_INJECT"] == protocol.OP_INJECT
    assert c["OP_GONE"] == protocol.OP_GONE


def test_frame_bytes_are_python_cans_on_random_messages() -> None:
    # The bench's send path packs classic data frames itself (cheaper): byte for byte
    # what python-can's socketcan interface would write, FD/remote/error frames included.
    import random

    import can
    from can.interfaces.socketcan.socketcan import build_can_frame

    from hilbench.vcan.pycan import frame_bytes

    rng = random.Random(7)
    for _ in range(5000):
        ext, fd = rng.random() < 0.5, rng.random() < 0.2
        n = rng.choice([0, 1, 8, 12, 64]) if fd else rng.randint(0, 8)
        msg = can.Message(arbitration_id=rng.getrandbits(29 if ext else 11), is_extended_id=ext,
                          is_fd=fd, data=bytes(rng.getrandbits(8) for _ in range(n)),
                          is_remote_frame=not fd and rng.random() < 0.1,
                          is_error_frame=rng.random() < 0.05,
                          bitrate_switch=rng.random() < 0.2,
                          error_state_indicator=rng.random() < 0.2)
        if not fd and rng.random() < 0.2:
            msg.dlc = rng.randint(0, 15)
        assert frame_bytes(msg) == build_can_frame(msg), msg


def test_classic_receive_path_is_the_general_one_on_random_datagrams() -> None:
    # Lockstep drains take classic frames by a short path: every field of the Message it
    # builds must be what the general path (dissect_can_frame, Message()) builds.
    import random
    import struct

    from hilbench.vcan.pycan import HilVcanBus

    bus = HilVcanBus.__new__(HilVcanBus)  # only its interface names are needed
    bus._names = {3: "vcan0", 4: "vcan1"}
    rng = random.Random(11)
    fields = [s for s in can_message_slots() if s != "__weakref__"]
    for _ in range(5000):
        can_id = rng.getrandbits(32)
        length = rng.randint(0, 8)
        header = struct.pack("=IBBBB", can_id, length, rng.getrandbits(8), rng.getrandbits(8),
                             rng.randint(0, 15))
        payload = bytes(rng.getrandbits(8) for _ in range(8))
        trailer = protocol.RX_TRAILER.pack(rng.getrandbits(63), rng.choice([3, 4]),
                                           rng.choice([0, 0x800, 0x4]), rng.getrandbits(8), 0)
        data = header + payload + trailer
        fast, general = bus._classic_message(data), bus._to_message(data)
        for name in fields:
            assert getattr(fast, name) == getattr(general, name), (name, data.hex())
            assert type(getattr(fast, name)) is type(getattr(general, name)), (name, data.hex())


def can_message_slots() -> tuple[str, ...]:
    import can

    return can.Message.__slots__
