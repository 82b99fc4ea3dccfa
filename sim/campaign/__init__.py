"""Benchmark campaigns: many runs from one spec, cached, in a process pool or on Dask.

A campaign spec (TOML; its keys and an example: ``docs/campaigns.md``) names scenario
files, wearers, controllers, seeds and sweeps; every combination is one task (scenario x
wearer x controller x sweep values x seed), or, with a ``[threshold]`` table, one
push-threshold search (:mod:`sim.threshold`), or, with a ``[fault_grid]`` table, one run
per phase, fault and severity (:mod:`sim.fault_grid`). The package's parts:

- :mod:`sim.campaign.spec`: :class:`CampaignSpec`, its parsing and validation (a bad spec
  raises :class:`CampaignError` before anything runs), and the :class:`Task` list;
- :mod:`sim.campaign.cache`: the cache keys (scenario and :func:`code_version`), the
  run files, the ``campaign.json`` index, :func:`load_results`;
- :mod:`sim.campaign.executors`: the local process pool and the Dask client;
- :mod:`sim.campaign.run`: :func:`run_campaign`, the rounds of a grid or a bisection.
"""

from sim.campaign.cache import code_version, load_results
from sim.campaign.run import CampaignResult, run_campaign
from sim.campaign.spec import (
    CampaignError,
    CampaignSpec,
    Sweep,
    Task,
    fault_tasks,
    load_campaign,
    parse_campaign,
    tasks,
    threshold_searches,
)

__all__ = [
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "Sweep",
    "Task",
    "code_version",
    "fault_tasks",
    "load_campaign",
    "load_results",
    "parse_campaign",
    "run_campaign",
    "tasks",
    "threshold_searches",
]
