"""Objects a process keeps until it exits, moved out of the cyclic collector's sight."""

from __future__ import annotations

import gc


def freeze_long_lived() -> None:
    """Move every object that exists now into the collector's permanent generation.

    Call it only where what exists will live as long as the process (the imports, the
    parser, the scenarios, a fork server's preload), for it is never collected again:
    the commands and the fork server decide that, not the library they use.
    Children forked afterwards then never walk, and so never copy, those pages in their
    own collections (the pattern `gc.freeze` is documented for), and the process's exit
    skips a pass over all of it: 40 ms at the end of `hilbench run` on this 2-core VM,
    and as much at the end of a campaign's fork server, whose exit a pipe on the
    campaign's output waits for."""
    gc.freeze()
