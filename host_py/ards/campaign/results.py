"""The results store's reader (``ards.campaign.store`` writes it): the plan and the finished
trials, in plan order, grouped by cell. Tables and resumes are made from what this reads, so a
resumed campaign reports exactly what an uninterrupted one would."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ards.campaign.plan import Cell, Plan
from ards.campaign.store import STORE_NAME


@dataclass
class TrialRow:
    key: str
    cell: str
    param_set: str
    population: str
    index: int
    seed: int
    scenario: str
    specimen: str
    strategy: str
    config_hash: str
    status: str  # 'ok' or 'error'
    outcome: str | None
    error: str | None
    attempts: int
    result: dict[str, Any]
    code_version: str | None
    worker: str | None
    report_dir: str | None
    finished_at: float


@dataclass
class CellResults:
    cell: Cell
    rows: list[TrialRow] = field(default_factory=list)  # finished trials, by index

    @property
    def ok(self) -> list[TrialRow]:
        return [r for r in self.rows if r.status == "ok"]

    @property
    def errors(self) -> list[TrialRow]:
        return [r for r in self.rows if r.status == "error"]


class StoreReader:
    def __init__(self, directory: str | Path) -> None:
        path = Path(directory) / STORE_NAME
        if not path.is_file():
            raise FileNotFoundError(f"{directory}: no campaign store ({STORE_NAME}) there")
        self.path = path
        self._conn = sqlite3.connect(path, timeout=30.0)

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> StoreReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def plan(self) -> Plan:
        (text,) = self._conn.execute("SELECT value FROM meta WHERE key = 'plan'").fetchone()
        return Plan.from_json(text)

    def rows(self) -> list[TrialRow]:
        cur = self._conn.execute(
            "SELECT key, cell, param_set, population, idx, seed, scenario, specimen, strategy, "
            "config_hash, status, outcome, error, attempts, result_json, code_version, worker, "
            "report_dir, finished_at FROM trials"
        )
        out = []
        for r in cur:
            vals = list(r)
            vals[14] = json.loads(vals[14])
            out.append(TrialRow(*vals))
        return out

    def finished_keys(self) -> set[str]:
        return {k for (k,) in self._conn.execute("SELECT key FROM trials")}

    def by_cell(self) -> list[CellResults]:
        """Every cell of the plan with its finished trials, in the plan's order."""
        plan = self.plan()
        cells = {c.name: CellResults(c) for c in plan.cells}
        for row in self.rows():
            if row.cell in cells:
                cells[row.cell].rows.append(row)
        for c in cells.values():
            c.rows.sort(key=lambda r: r.index)
        return list(cells.values())
