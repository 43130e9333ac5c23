"""SIGINT and SIGTERM as a clean stop: the signal becomes an `Interrupted` exception in the
main thread, so every `finally` runs (the DUT's processes are ended, the CAN hub and the
Zenoh session closed) and the command can write what it finished before it exits.

A second signal while the bench is stopping is ignored: the stop is bounded (the DUT's
grace period, then SIGKILL), and cutting it short would leave processes behind.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The command was asked to stop by `signum`; exits 128 + signum, like the shell."""

    def __init__(self, signum: int, detail: str = "") -> None:
        super().__init__(signum, detail)
        self.signum, self.detail = signum, detail

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def _stop(signum: int, _frame: object) -> None:
    for s in SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within this block SIGINT and SIGTERM raise Interrupted (main thread only)."""
    try:
        previous = {s: signal.signal(s, _stop) for s in SIGNALS}
    except ValueError:  # not the main thread: leave signals as they are
        yield
        return
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
