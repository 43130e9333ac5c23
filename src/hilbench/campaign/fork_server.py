"""The campaign's fork server: one warm interpreter that every forked run starts from.

Kept apart from the rest of the campaign package and light to import, so that the
campaign command can start the server before it imports anything else: the server's
preload (warm.py, ~0.7 s) then overlaps the campaign's own start-up and planning
instead of holding up every worker's first run.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
import threading

#: How a campaign starts its runs: EXEC a fresh interpreter each, FORK from this server.
EXEC, FORK = "exec", "fork"
LAUNCHERS = (EXEC, FORK)
#: What the fork server imports before forking runs: the whole of `hilbench run`, with the
#: CAN database and the FMU's description already read (warm.py says what and why).
FORK_PRELOAD = ("hilbench.campaign.warm",)

_lock = threading.Lock()
_context: multiprocessing.context.ForkServerContext | None = None


def fork_context() -> multiprocessing.context.ForkServerContext:
    """The fork-server context runs are started from (made once per process)."""
    global _context
    with _lock:
        if _context is None:
            ctx = multiprocessing.get_context("forkserver")
            # Imported once by the fork server; each run forks from it instead of paying
            # for an interpreter, these imports and the caches warm.py fills (about 0.7
            # CPU-s a run).
            ctx.set_forkserver_preload(list(FORK_PRELOAD))
            _context = ctx
        return _context


def warm_fork_server() -> None:
    """Start the fork server now, so that it imports FORK_PRELOAD on another core while
    the campaign starts and plans its runs, rather than holding up the first runs."""
    from multiprocessing import forkserver

    fork_context()
    forkserver.ensure_running()
