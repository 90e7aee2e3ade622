"""Campaigns of simulated trials: a plan (cells of parameter set x population), executors that
run its trials (a local process pool or Dask distributed), a SQLite results store written as each
trial finishes, and the tables read back from it. ``docs/campaigns.md`` has the design."""

from __future__ import annotations

from ards.campaign.plan import Cell, Plan, TrialJob, plan_from_sweep, single_plan

__all__ = ["Cell", "Plan", "TrialJob", "plan_from_sweep", "single_plan"]
