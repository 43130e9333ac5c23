"""Reading the kernel's small status files (/proc, cgroupfs) cheaply."""

from __future__ import annotations

import os


def read_small(path: str) -> str:
    """A small /proc or cgroup file in one read(2). Path.read_text costs ~60 us here against
    ~6 us for this, and the watch reads a dozen files every 0.1 s of sim time, which in
    lockstep comes round every few milliseconds."""
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    try:
        return os.read(fd, 1 << 16).decode(errors="replace")
    finally:
        os.close(fd)
