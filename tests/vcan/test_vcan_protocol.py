"""protocol.py must mirror hilvcan_proto.h: compare struct sizes and constants with the C."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from bench.vcan import protocol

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
