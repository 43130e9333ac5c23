"""The DUT's serial port: a pty whose far side the bench holds, and can pull out.

A USB serial board that is unplugged takes its device with it: the controller's open
port hangs up (poll reports POLLHUP, reads return 0 or EIO) and the path goes away
until the board is back, when the same path names a new device. `PtyPort(link)` plays
that: the DUT is given `link`, a symlink to the pty's device; `set_plugged(False)` closes
the bench's side (the DUT's port hangs up) and removes the link, `set_plugged(True)`
opens a new pty and puts the link back. Without a link the port cannot be unplugged
(the path the DUT holds is the pty's own).
"""

from __future__ import annotations

import contextlib
import os
import threading
import tty
from pathlib import Path


class PtyPort:
    """The pty the ultrasonic node writes into and the DUT reads from."""

    def __init__(self, link: Path | None = None) -> None:
        self.link = link
        self.master: int | None = None
        self.slave: int | None = None
        self.device = ""
        self.hangups = 0
        self._lock = threading.Lock()  # a node's reader thread and the stepping thread
        self._open()

    @property
    def path(self) -> str:
        """What the DUT opens: the link (hot-pluggable) or the pty's device."""
        return str(self.link) if self.link is not None else self.device

    @property
    def hotplug(self) -> bool:
        """Whether `set_plugged(False)` hangs the DUT's port up."""
        return self.link is not None

    def _open(self) -> None:
        master, slave = os.openpty()
        tty.setraw(master)
        os.set_blocking(master, False)
        self.master, self.slave, self.device = master, slave, os.ttyname(slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".new")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self.device)
            tmp.replace(self.link)

    def _close(self) -> None:
        for fd in (self.master, self.slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = None

    def set_plugged(self, plugged: bool) -> None:
        """Unplug (hang up, path gone) or plug back (a new pty behind the same path)."""
        if self.link is None:
            return
        with self._lock:
            if plugged and self.master is None:
                self._open()
            elif not plugged and self.master is not None:
                with contextlib.suppress(FileNotFoundError):
                    self.link.unlink()
                # The bench's side closes: the DUT's open port hangs up, as a USB board's
                # does when it is pulled out.
                self._close()
                self.hangups += 1

    def close(self) -> None:
        """Release the pty (and the link); safe to call more than once."""
        with self._lock:
            self._close()
            if self.link is not None:
                with contextlib.suppress(FileNotFoundError):
                    self.link.unlink()
