"""A campaign's runs die with it: PR_SET_PDEATHSIG, set in each run's process.

Kept apart from execute.py so that a run forked from the fork server needs only this
(and child.py), not the campaign's planning modules.
"""

from __future__ import annotations

import ctypes
import os
import signal

#: Exit status of a run process that found its campaign gone before it started.
EXIT_ORPHANED = 75
_PR_SET_PDEATHSIG = 1
try:
    # Resolved now, not in the forked child: loading libc there could deadlock on a lock
    # another thread held at fork time.
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):  # not Linux: runs then outlive a SIGKILLed campaign
    _prctl = None


def die_with_parent(campaign_pid: int) -> None:
    """SIGTERM this process when its parent dies; exit now if the campaign already has."""
    if _prctl is None:
        return
    _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    # The campaign may have died between our fork and the prctl: then no signal will come.
    try:
        os.kill(campaign_pid, 0)
    except ProcessLookupError:
        os._exit(EXIT_ORPHANED)
