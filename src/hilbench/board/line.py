"""The board's end of its USB cable: a connection to QEMU's USB serial adapter.

QEMU's `usb-serial` device (an FTDI FT232 to its guest) is attached to the guest's USB
bus only while its chardev is connected, and detached when the chardev closes. With the
chardev a unix socket QEMU listens on (`-chardev socket,id=b,path=SOCK,server=on,wait=off`),
connecting to SOCK plugs the adapter in (the guest's ftdi_sio makes /dev/ttyUSB0) and
closing the connection pulls it out (the device and the guest's open port go away).
`UsbLine` is that plug, shaped like hilbench.nodes.pty_port.PtyPort (`master`,
`set_plugged`), so the ultrasonic emulator writes into it as into the DUT's pty.
"""

from __future__ import annotations

import contextlib
import re
import socket
import threading
import time
from pathlib import Path

from hilbench.errors import BadInput

#: How often a socket that is not there yet (QEMU still starting) is tried again.
CONNECT_RETRY_S = 0.1


class LineSpecError(ValueError, BadInput):
    """`--line` is not `unix:PATH`. Exits 2."""


class LineUnavailable(ConnectionError, BadInput):
    """Nothing listens on the line's socket within the time given. Exits 2."""


def parse_line_spec(text: str) -> Path:
    """`unix:PATH` -> the chardev socket's path."""
    m = re.fullmatch(r"unix:(?P<path>.+)", text.strip())
    if m is None:
        raise LineSpecError(f"--line {text!r}: give unix:PATH, the socket of QEMU's "
                            "`-chardev socket,id=ID,path=PATH,server=on,wait=off` that its "
                            "`-device usb-serial,chardev=ID` uses")
    return Path(m["path"]).expanduser()


class UsbLine:
    """Plugged: connected to the adapter's chardev socket; unplugged: not connected."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock: socket.socket | None = None
        self.plugs = 0
        self.unplugs = 0
        self.hangups = 0  # QEMU closed the connection itself (it exited)
        self._lock = threading.Lock()

    @property
    def master(self) -> int | None:
        """The descriptor to write the board's bytes to; None while unplugged."""
        sock = self.sock
        return None if sock is None else sock.fileno()

    @property
    def hotplug(self) -> bool:
        return True

    def connect(self, timeout: float) -> None:
        """Plug in, waiting up to `timeout` s for QEMU to listen; LineUnavailable if not."""
        deadline = time.monotonic() + timeout
        while not self._try_plug():
            if time.monotonic() > deadline:
                raise LineUnavailable(f"--line unix:{self.path}: nothing listens there after "
                                      f"{timeout:.0f} s; is QEMU running with that "
                                      "`-chardev socket,...,server=on`?")
            time.sleep(CONNECT_RETRY_S)

    def _try_plug(self) -> bool:
        with self._lock:
            if self.sock is not None:
                return True
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                sock.connect(str(self.path))
            except OSError:
                sock.close()
                return False
            sock.setblocking(False)
            self.sock = sock
            self.plugs += 1
            return True

    def _unplug(self) -> None:
        with self._lock:
            sock, self.sock = self.sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.close()
            self.unplugs += 1

    def set_plugged(self, plugged: bool) -> None:
        """Pull the cable out (close the connection) or put it back (connect again)."""
        if plugged:
            self._drain()
            if self.sock is None:
                self._try_plug()
        elif self.sock is not None:
            self._unplug()

    def _drain(self) -> None:
        """Read and drop what the guest wrote to the adapter (the board takes no input), and
        notice QEMU closing its end."""
        sock = self.sock
        if sock is None:
            return
        try:
            while sock.recv(4096):
                pass
        except BlockingIOError:
            return
        except OSError:
            pass
        # End of stream or an error: QEMU went away. Tried again at the next plug-in.
        self.hangups += 1
        self._unplug()

    def close(self) -> None:
        """Unplug for good; safe to call more than once."""
        self._unplug()
