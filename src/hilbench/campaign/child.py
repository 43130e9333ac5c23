"""`python -m hilbench.campaign.child run ...`: `hilbench run` for one campaign run.

`run_forked` is the same for a run forked from the campaign's fork server.

The campaign starts it with PR_SET_PDEATHSIG = SIGTERM, so a campaign killed
with SIGKILL still stops its runs; here SIGTERM becomes KeyboardInterrupt so
the runner's cleanup stops the DUT and the CAN hub instead of orphaning them.
"""

from __future__ import annotations

import signal
import sys


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run_forked(args: list[str], log_path: str, campaign_pid: int) -> None:
    """The fork server's entry: `hilbench run ARGS` with output to `log_path`."""
    import os

    from hilbench.campaign.orphan import die_with_parent

    # Our parent is the fork server, which exits when the campaign does.
    die_with_parent(campaign_pid)
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    from hilbench.cli import main as hilbench

    sys.exit(hilbench(args))


def main() -> int:
    """Run `hilbench` with this process's arguments, SIGTERM turned into a clean stop."""
    signal.signal(signal.SIGTERM, _interrupt)
    from hilbench.cli import main as hilbench

    return hilbench(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
