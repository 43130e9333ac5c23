"""Fault-injection campaigns: many isolated runs, durable, resumable, summarised.

Public API::

    load_campaign(path) -> Campaign                 # hilbench.campaign.spec
    plan(campaign) -> list[PlannedRun]              # hilbench.campaign.design
    run_campaign(campaign, out_dir, executor=None, workers=1, on_outcome=None) -> CampaignRun
    CampaignStore(out_dir / STORE_FILE)             # the SQLite store (plan, attempts, runs)
    summarise(name, store.plan(), store.final_runs()) -> Summary
    minimise(task, fault, out_dir, budget=12) -> Minimised
    write_page(summary, out_dir, minimised=()) -> Path   # campaign.html
"""

import importlib
from typing import Any

#: Where each public name lives. Imported on first use (PEP 562), so that a light submodule
#: (fork_server) can be imported without the rest: the campaign command starts its fork
#: server before anything else.
_HOMES = {
    "PlannedRun": "design", "fault_arg": "design", "plan": "design",
    "CampaignRun": "engine", "run_campaign": "engine", "store_path": "engine",
    "RunOutcome": "execute", "RunTask": "execute", "execute_run": "execute",
    "make_task": "execute", "Minimised": "minimise", "minimise": "minimise",
    "write_page": "page", "Campaign": "spec", "CampaignError": "spec",
    "load_campaign": "spec", "STORE_FILE": "store", "CampaignStore": "store",
    "StoreMismatch": "store", "Summary": "summary", "classify": "summary",
    "summarise": "summary", "wilson": "summary",
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'hilbench.campaign' has no attribute {name!r}")
    return getattr(importlib.import_module(f"hilbench.campaign.{home}"), name)


__all__ = [
    "STORE_FILE", "Campaign", "CampaignError", "CampaignRun", "CampaignStore", "Minimised",
    "PlannedRun", "RunOutcome", "RunTask", "StoreMismatch", "Summary", "classify",
    "execute_run", "fault_arg", "load_campaign", "make_task", "minimise", "plan",
    "run_campaign", "store_path", "summarise", "wilson", "write_page",
]
