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


_deferring = 0
_pending: int | None = None


def _stop(signum: int, _frame: object) -> None:
    global _pending
    for s in SIGNALS:
        with contextlib.suppress(ValueError):
            if signal.getsignal(s) is _stop:
                signal.signal(s, signal.SIG_IGN)
    if _deferring:
        _pending = signum  # raised when the cleanup under way is done
        return
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within this block SIGINT and SIGTERM raise Interrupted (main thread only). A signal
    ignored when the command started (SIGINT of a background job) stays ignored."""
    previous: dict[int, object] = {}
    try:
        for s in SIGNALS:
            if signal.getsignal(s) is not signal.SIG_IGN:
                previous[s] = signal.signal(s, _stop)
    except ValueError:  # not the main thread: leave signals as they are
        pass
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)  # type: ignore[arg-type]


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """A cleanup that must not be cut short (ending the DUT's processes): a stop signal that
    comes meanwhile is raised as Interrupted once the block is done."""
    global _deferring, _pending
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1
        if not _deferring and _pending is not None:
            signum, _pending = _pending, None
            raise Interrupted(signum)
