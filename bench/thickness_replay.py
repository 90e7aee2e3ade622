"""The planner's thickness estimate replayed on a finished campaign's trials, against the truth.

For each trial of a campaign directory it pairs every cycle's completion ratings (COMPLETION)
with the depth of the path they rate (TRAJECTORY, below the world's true surface), runs
``ards.planner.thickness.estimate_thickness`` over them with the campaign's estimator settings
and with other rating bands, and prints the estimate's error against the scorer's thickness at
the 32 points (bias, max, min, mm). A positive bias puts the planner's floor that much too deep:
into the membrane or dura. It reads ground truth, so it is a benchmark, never the workflow.

    .venv/bin/python bench/thickness_replay.py out/campaign-mouse-skull-0 [--band 0.2 0.9] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ards.campaign.results import StoreReader
from ards.config import from_mapping
from ards.drill_path import sample_angles
from ards.planner.thickness import ThicknessEstimateConfig, estimate_thickness
from ards.report.record import TrialRecord
from ards.workflow import WorkflowConfig

from sim_devices.params import WorldConfig
from sim_devices.world import World


def history(rec: TrialRecord, world: World, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(levels, depths) per rated cycle at the n sample points (the dense path's every k-th)."""
    geo = world.state().geometry
    paths = {m.cycle: m for m in rec.trajectory}
    levels, depths = [], []
    for c in sorted(m.cycle for m in rec.completion):
        m = paths.get(c)
        if m is None:
            continue
        k = m.num_points // n
        x, y, z = (np.asarray(v[: m.num_points])[::k][:n] for v in (m.x_mm, m.y_mm, m.z_mm))
        depths.append(geo.surface_z(x, y) - z)
        levels.append(np.asarray(next(q for q in rec.completion if q.cycle == c).level[:n]))
    return np.array(levels), np.array(depths)


def replay(directory: Path, bands: list[list[float]]) -> list[dict[str, Any]]:
    out = []
    with StoreReader(directory) as reader:
        plan = reader.plan()
        cells = {c.name: c for c in plan.cells}
        rows = [r for r in reader.rows() if r.status == "ok" and r.report_dir]
    for r in rows:
        cell = cells[r.cell]
        wf = from_mapping(WorkflowConfig, cell.workflow, "workflow")
        world = World(cell.scenario, r.seed, config=from_mapping(WorldConfig, cell.world, "world"))
        n = wf.planner.num_points
        levels, depths = history(TrialRecord.load(Path(r.report_dir) / "trial.lcmlog"), world, n)
        geo = world.state().geometry
        truth = np.interp(sample_angles(n), geo.bin_angles, geo.thickness_mm, period=2 * np.pi)
        row: dict[str, Any] = {"index": r.index, "seed": r.seed, "cycles": len(levels)}
        for band in [list(wf.planner.thickness.band), *bands]:
            est_cfg = ThicknessEstimateConfig(**{**vars(wf.planner.thickness), "band": band})
            err = estimate_thickness(levels, depths, est_cfg) - truth
            row[f"band {band[0]:g}-{band[1]:g}"] = {
                "bias_mm": round(float(np.nanmean(err)), 4) if np.isfinite(err).any() else None,
                "max_mm": round(float(np.nanmax(err)), 4) if np.isfinite(err).any() else None,
                "min_mm": round(float(np.nanmin(err)), 4) if np.isfinite(err).any() else None,
            }
        out.append(row)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaign", type=Path, help="a campaign directory (its campaign.sqlite)")
    ap.add_argument(
        "--band", nargs=2, type=float, action="append", default=[], help="another rating band"
    )
    ap.add_argument("--json", action="store_true", help="the figures as JSON")
    args = ap.parse_args()
    try:
        rows = replay(args.campaign, args.band)
    except FileNotFoundError as exc:
        print(f"thickness_replay: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        bands = "; ".join(
            f"{k}: bias {v['bias_mm']}, max {v['max_mm']}, min {v['min_mm']}"
            for k, v in row.items()
            if k.startswith("band")
        )
        print(f"trial {row['index']} seed {row['seed']} ({row['cycles']} cycles): {bands}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
