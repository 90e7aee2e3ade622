"""The results store's writer: one SQLite file per campaign directory, one row per finished trial.

Each row is committed the moment its trial finishes (WAL journal, synchronous=FULL), so killing
the client loses only the trials in flight. The plan is stored with the rows (table ``meta``),
which is what ``--resume`` runs from. ``ards.campaign.results`` is the only reader.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path
from typing import Any

from ards.campaign.plan import Plan, TrialJob

STORE_NAME = "campaign.sqlite"
SCHEMA_VERSION = 1
SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
    key TEXT PRIMARY KEY,          -- PARAMS/POPULATION/NNN, unique in the campaign
    cell TEXT NOT NULL,
    param_set TEXT NOT NULL,
    population TEXT NOT NULL,
    idx INTEGER NOT NULL,          -- 1-based within the cell
    seed INTEGER NOT NULL,
    scenario TEXT NOT NULL,
    specimen TEXT NOT NULL,        -- 'egg' today
    strategy TEXT NOT NULL,        -- palpation strategy: 'deflection' today
    config_hash TEXT NOT NULL,
    status TEXT NOT NULL,          -- 'ok': the trial ran (any outcome); 'error': failed twice
    outcome TEXT,
    error TEXT,                    -- the reason, for status 'error'
    attempts INTEGER NOT NULL,
    result_json TEXT NOT NULL,     -- the `ards trial --json` object
    code_version TEXT,             -- package version + git describe, as the worker had it
    worker TEXT,                   -- host:pid
    report_dir TEXT,               -- on the worker's host
    finished_at REAL NOT NULL      -- unix time
);
"""


class StoreExists(Exception):
    """The directory already holds a campaign."""


class StoreWriter:
    def __init__(self, conn: sqlite3.Connection) -> None:
        self._conn = conn

    @staticmethod
    def _connect(path: Path) -> sqlite3.Connection:
        conn = sqlite3.connect(path, isolation_level=None, timeout=30.0)  # autocommit per row
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=FULL")
        conn.executescript(SCHEMA)
        return conn

    @classmethod
    def create(cls, plan: Plan) -> StoreWriter:
        """A new store in the plan's directory, holding the plan."""
        out = Path(plan.out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / STORE_NAME
        if path.exists():
            raise StoreExists(f"{out} already holds a campaign ({STORE_NAME})")
        conn = cls._connect(path)
        with conn:
            conn.execute("BEGIN")
            conn.executemany(
                "INSERT INTO meta (key, value) VALUES (?, ?)",
                [
                    ("schema_version", str(SCHEMA_VERSION)),
                    ("plan", plan.to_json()),
                    ("created_at", str(time.time())),
                ],
            )
        return cls(conn)

    @classmethod
    def open(cls, directory: str | Path) -> StoreWriter:
        """The store of an existing campaign (for --resume)."""
        path = Path(directory) / STORE_NAME
        if not path.is_file():
            raise FileNotFoundError(f"{directory}: no campaign store ({STORE_NAME}) there")
        return cls(cls._connect(path))

    def record(
        self,
        job: TrialJob,
        result: dict[str, Any],
        *,
        attempts: int,
        error: str | None = None,
        code_version: str | None = None,
        worker: str | None = None,
        report_dir: str | None = None,
    ) -> None:
        self._conn.execute(
            "INSERT OR REPLACE INTO trials (key, cell, param_set, population, idx, seed, "
            "scenario, specimen, strategy, config_hash, status, outcome, error, attempts, "
            "result_json, code_version, worker, report_dir, finished_at) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                job.key,
                job.cell,
                job.param_set,
                job.population,
                job.index,
                job.seed,
                job.scenario,
                job.specimen,
                job.strategy,
                job.config_hash,
                "error" if error is not None else "ok",
                result.get("outcome"),
                error,
                attempts,
                json.dumps(result, default=str, sort_keys=True),
                code_version,
                worker,
                report_dir,
                time.time(),
            ),
        )

    def close(self) -> None:
        self._conn.close()
