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

from hilbench.campaign.design import PlannedRun, fault_arg, plan
from hilbench.campaign.engine import CampaignRun, run_campaign, store_path
from hilbench.campaign.execute import RunOutcome, RunTask, execute_run, make_task
from hilbench.campaign.minimise import Minimised, minimise
from hilbench.campaign.page import write_page
from hilbench.campaign.spec import Campaign, CampaignError, load_campaign
from hilbench.campaign.store import STORE_FILE, CampaignStore, StoreMismatch
from hilbench.campaign.summary import Summary, classify, summarise, wilson

__all__ = [
    "STORE_FILE", "Campaign", "CampaignError", "CampaignRun", "CampaignStore", "Minimised",
    "PlannedRun", "RunOutcome", "RunTask", "StoreMismatch", "Summary", "classify",
    "execute_run", "fault_arg", "load_campaign", "make_task", "minimise", "plan",
    "run_campaign", "store_path", "summarise", "wilson", "write_page",
]
