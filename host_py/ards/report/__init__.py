"""Trial reports from a trial's LCM log and the scorer's verdict: the paper's Table-1 layout, the
phase timeline, PNG plots and a JSON summary."""

from __future__ import annotations

from ards.report.record import TrialRecord
from ards.report.summary import PhaseSpan, TrialSummary, summarise, summary_from_dict, timeline
from ards.report.table import (
    PAPER,
    campaign_figures,
    comparison_table,
    ratio_ci,
    sweep_table,
    trial_table,
)
from ards.report.write import report_markdown, write_report

__all__ = [
    "PAPER",
    "PhaseSpan",
    "TrialRecord",
    "TrialSummary",
    "campaign_figures",
    "comparison_table",
    "ratio_ci",
    "report_markdown",
    "summarise",
    "summary_from_dict",
    "sweep_table",
    "timeline",
    "trial_table",
    "write_report",
]
