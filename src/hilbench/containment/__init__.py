"""Containment of the device under test: one unit of processes, limits, a clean end.

`ProcessUnit` starts the DUT in its own session, process group and (where one can be made)
cgroup, with per-DUT resource limits (`DutLimits`), watches it during the run and ends all
of it at the end. See README.md in this folder.
"""

from hilbench.containment.limits import (
    DEFAULT_LIMITS,
    DutLimits,
    LimitError,
    limit_args,
    limits_from_args,
    limits_from_table,
)
from hilbench.containment.unit import GRACE_S, ProcessUnit, become_subreaper

__all__ = ["DEFAULT_LIMITS", "GRACE_S", "DutLimits", "LimitError", "ProcessUnit",
           "become_subreaper", "limit_args", "limits_from_args", "limits_from_table"]
