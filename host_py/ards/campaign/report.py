"""A campaign's report from what the store holds: each cell's trials in the Table-1 layout, the
cells side by side with the paper's figures (``campaign.md``), and the same as data
(``campaign.json``, ``--json``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from ards.campaign.plan import Plan
from ards.campaign.results import CellResults, StoreReader
from ards.campaign.store import STORE_NAME
from ards.config import ConfigError
from ards.report import campaign_figures, summary_from_dict, sweep_table, trial_table
from ards.report.table import CASE_NAMES, PAPER


def cell_figures(cell: CellResults) -> dict[str, Any]:
    figures = campaign_figures([summary_from_dict(r.result) for r in cell.ok])
    figures["errors"] = len(cell.errors)
    figures["planned"] = len(cell.cell.seeds)
    figures["specimen"] = cell.cell.specimen
    if cell.cell.specimen == "mouse-skull":
        # The scorer's dura verdict (None on an egg, or from a trial of an older version).
        known = [
            r.result["dura_damaged"] for r in cell.ok if r.result.get("dura_damaged") is not None
        ]
        figures["dura_damaged_count"] = sum(bool(v) for v in known)
        figures["dura_damaged_known"] = len(known)
        figures["brain_compressed_count"] = sum(
            bool(r.result.get("brain_compressed")) for r in cell.ok
        )
    return figures


def campaign_markdown(plan: Plan, cells: list[CellResults]) -> str:
    return cells_markdown(plan.title, cells)


def compared_cells(specs: list[str]) -> list[CellResults]:
    """The cells of finished campaigns, for one table: each ``DIR`` (all its cells) or
    ``DIR:CELL`` (that one), named ``DIR`` when the campaign has one cell, else ``DIR: CELL``."""
    out = []
    for spec in specs:
        directory, _, wanted = spec.partition(":")
        if not (Path(directory) / STORE_NAME).exists():
            raise ConfigError(f"--compare {spec}: no campaign store in {directory}")
        with StoreReader(directory) as reader:
            cells = reader.by_cell()
        single = len(cells) == 1
        if wanted:
            names = [c.cell.name for c in cells]
            cells = [c for c in cells if c.cell.name == wanted]
            if not cells:
                raise ConfigError(f"--compare {spec}: no cell {wanted!r} (cells: {names})")
        label = Path(directory).name
        for c in cells:
            name = label if single else f"{label}: {c.cell.name}"
            out.append(CellResults(replace(c.cell, name=name), c.rows))
    return out


def cells_markdown(title: str, cells: list[CellResults]) -> str:
    md = [f"# ARDS campaign: {title}", ""]
    for c in cells:
        if len(cells) > 1:
            md += [f"## {c.cell.name}", ""]
        md += [trial_table([summary_from_dict(r.result) for r in c.ok]), ""]
        for r in c.errors:
            md.append(
                f"- trial {r.index} (seed {r.seed}): error after {r.attempts} attempts: {r.error}"
            )
        missing = len(c.cell.seeds) - len(c.rows)
        if missing:
            md.append(f"- {missing} of {len(c.cell.seeds)} trials not run yet (`--resume`)")
        if c.errors or missing:
            md.append("")
    skull = any(c.cell.specimen == "mouse-skull" for c in cells)
    md += [
        "## Against the group's mouse results" if skull else "## Against the paper",
        "",
        sweep_table([(c.cell.name, cell_figures(c)) for c in cells]),
        "",
        "Ratios with their 95 % Wilson score intervals. Cases: "
        + "; ".join(f"{k}: {v}" for k, v in CASE_NAMES.items()),
        "",
    ]
    return "\n".join(md)


def campaign_document(plan: Plan, cells: list[CellResults]) -> dict[str, Any]:
    trials = []
    for c in cells:
        for r in c.rows:
            trials.append(
                {
                    **r.result,
                    "key": r.key,
                    "cell": r.cell,
                    "param_set": r.param_set,
                    "population": r.population,
                    "specimen": r.specimen,
                    "strategy": r.strategy,
                    "status": r.status,
                    "attempts": r.attempts,
                    "config_hash": r.config_hash,
                    "code_version": r.code_version,
                    "worker": r.worker,
                    "report_dir": r.report_dir,
                }
            )
    cell_docs = [
        {
            "name": c.cell.name,
            "param_set": c.cell.param_set,
            "population": c.cell.population,
            "scenario": c.cell.scenario,
            "config_hash": plan.config_hash(c.cell),
            "figures": cell_figures(c),
        }
        for c in cells
    ]
    doc: dict[str, Any] = {
        "title": plan.title,
        "plan_id": plan.id,
        "trials": trials,
        "cells": cell_docs,
        "paper": PAPER,
    }
    if len(cell_docs) == 1:
        doc["figures"] = cell_docs[0]["figures"]
    return doc
