"""`python -m bench.campaign.child run ...`: `hilbench run` for one campaign run.

The campaign starts it with PR_SET_PDEATHSIG = SIGTERM, so a campaign killed
with SIGKILL still stops its runs; here SIGTERM becomes KeyboardInterrupt so
the runner's cleanup stops the DUT and the CAN hub instead of orphaning them.
"""

from __future__ import annotations

import signal
import sys


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main() -> int:
    """Run `hilbench` with this process's arguments, SIGTERM turned into a clean stop."""
    signal.signal(signal.SIGTERM, _interrupt)
    from bench.cli import main as hilbench

    return hilbench(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
