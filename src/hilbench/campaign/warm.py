"""What the campaign's fork server does once so that every run forked from it starts warm.

multiprocessing's fork server can only be told to import modules before it forks, so
importing this module is the warm-up: it imports everything `hilbench run` runs with
(the run command and its parser, the lockstep clock, the report) and
fills the per-process caches a run would otherwise fill for itself each time: the
CAN database parsed (`protocol.can_codec`), the chair FMU extracted and its model
description read and validated (`plant.fmu`), the in-process hub's library loaded.
A run forked afterwards inherits all of it; each run still instantiates its own FMU,
so runs share nothing that changes.

Nothing here may fail the campaign: a part that cannot be warmed (the FMU not built)
is left for the run, which then reports it as it always does.
"""

from __future__ import annotations

import contextlib
import importlib

#: What a forked run imports (tests/campaign/test_fork_server_warm.py lists what is missing).
RUN_MODULES = (
    "can.interfaces.socketcan", "hilbench.campaign.child", "hilbench.campaign.orphan",
    "hilbench.cli", "hilbench.commands.run",
    "hilbench.drivers.factory", "hilbench.faults.injector", "hilbench.faults.oracles",
    "hilbench.hardware_side", "hilbench.history.build", "hilbench.lockstep.clock",
    "hilbench.lockstep.seam", "hilbench.nodes.simavr_ring", "hilbench.reports.html",
    "hilbench.reports.junit", "hilbench.reports.outdir", "hilbench.run_pool", "hilbench.runner",
    "hilbench.vcan.backend", "hilbench.vcan.inproc", "hilbench.vcan.pycan", "rich._emoji_codes",
    "rich.console", "rich.live", "rich.markup", "rich.status", "rich.table",
)

for _name in RUN_MODULES:
    importlib.import_module(_name)

from hilbench.cli import build_parser  # noqa: E402 (imported by the loop above)
from hilbench.long_lived import freeze_long_lived  # noqa: E402
from hilbench.plant.fmu import ChairModel  # noqa: E402
from hilbench.protocol.can_codec import WheelchairCan  # noqa: E402
from hilbench.vcan.inproc import load_library  # noqa: E402

# A run builds only its own command's parser (cli.build_parser): so does the warm-up, and
# the other commands' modules stay out of the server.
build_parser(command="run")
with contextlib.suppress(Exception):
    WheelchairCan()
with contextlib.suppress(Exception):
    ChairModel.default_parameters()
with contextlib.suppress(Exception):
    load_library()  # the in-process hub a lockstep run turns

# All of the above lives as long as the server does.
freeze_long_lived()
