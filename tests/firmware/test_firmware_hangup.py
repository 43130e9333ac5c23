"""The controller survives its serial port hanging up (USB board pulled, pty closed).

Found on this bench: a controller whose ring's pty master went away span in its poll
loop at ~75 % of a core for an hour. A hung-up tty polls POLLIN|POLLHUP and reads 0.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

from hilbench.vcan.namespace import VcanNamespace


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_hung_up_serial_port_is_dropped_not_spun_on(firmware_built) -> None:
    with VcanNamespace() as ns:
        ns.up("vcan0")
        master, slave = os.openpty()
        path = os.ttyname(slave)
        os.close(slave)
        proc = subprocess.Popen(
            [str(firmware_built / "wheelchair-assist"), "--can", "vcan0", "--ultrasonic", path],
            env=ns.child_env(dict(os.environ)), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            time.sleep(0.5)
            os.close(master)  # the board is gone
            time.sleep(2.0)
            cpu = _cpu_seconds(proc.pid)
            assert proc.poll() is None, "the controller must keep running (and safe-stop)"
        finally:
            proc.terminate()
            _out, err = proc.communicate(timeout=10)
    assert cpu < 0.5, f"{cpu:.2f} CPU-s in 2.5 s: spinning on the hung-up port"
    assert b"hang-up; safe stop" in err
    assert proc.returncode == 0
