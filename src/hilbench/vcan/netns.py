"""A private network namespace per run: kernel CAN interfaces no other run can see.

Kernel interface names are global to a network namespace, so two runs that
both use `vcan0` in the machine's namespace hear each other's frames and
delete each other's interfaces. Each run instead gets a namespace of its own,
held by a file descriptor (no global name, no process to reap): the run's
vcans are created in it, the DUT is started in it (and sees the names it was
given), and the bench's own CAN sockets are opened in it. Closing the last
reference removes the namespace with its interfaces.

A network namespace belongs to a thread, not to a process: `inside()` moves
only the calling thread in and back, and a socket stays in the namespace it
was made in, as does a child process started from that thread.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import threading
from collections.abc import Iterator

CLONE_NEWNET = 0x40000000
_THREAD_NETNS = "/proc/thread-self/ns/net"
_libc = ctypes.CDLL(None, use_errno=True)


def _call(fn: str, *args: int) -> None:
    if getattr(_libc, fn)(*args) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"{fn}(CLONE_NEWNET): {os.strerror(err)}")


def create() -> int:
    """A new, empty network namespace, as an O_CLOEXEC fd the caller owns.

    Made on a throwaway thread, so the calling thread stays where it is.
    Raises PermissionError without CAP_SYS_ADMIN.
    """
    result: list[int | BaseException] = []

    def make() -> None:
        try:
            _call("unshare", CLONE_NEWNET)
            result.append(os.open(_THREAD_NETNS, os.O_RDONLY | os.O_CLOEXEC))
        except BaseException as exc:  # handed to the caller's thread below
            result.append(exc)

    maker = threading.Thread(target=make, name="netns-create")
    maker.start()
    maker.join()
    if isinstance(result[0], BaseException):
        raise result[0]
    return result[0]


@contextlib.contextmanager
def inside(fd: int) -> Iterator[None]:
    """Run the block with the calling thread in namespace `fd`, then move it back."""
    home = os.open(_THREAD_NETNS, os.O_RDONLY | os.O_CLOEXEC)
    try:
        _call("setns", fd, CLONE_NEWNET)
        try:
            yield
        finally:
            _call("setns", home, CLONE_NEWNET)
    finally:
        os.close(home)
