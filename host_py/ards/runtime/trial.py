"""One simulated trial from start to report: the lockstep runtime, the scorer's verdict, the
report directory. Used by ``ards trial``, ``ards campaign`` (in worker processes) and
``bench/trial.py``."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ards.report import write_report
from ards.runtime.lockstep import LockstepConfig, LockstepTrial
from ards.workflow import WorkflowConfig, load_config
from ards.workflow.palpation import press_dict

JSON_KEYS = (
    "scenario",
    "seed",
    "outcome",
    "successful",
    "detachable",
    "total_time_s",
    "palpation_time_s",
    "palpation_rounds",
    "repeat_drilling_rounds",
    "max_force_n",
    "wall_time_s",
)


def known_scenarios() -> list[str]:
    from sim_devices.scenarios.catalog import SCENARIOS

    return list(SCENARIOS)


def run_trial(
    scenario: str,
    seed: int,
    out_dir: str | Path,
    *,
    config: WorkflowConfig | str | Path | None = None,
    runtime: LockstepConfig | None = None,
    progress: Callable[[LockstepTrial], None] | None = None,
    plots: bool = True,
    world: Any = None,
    world_config: Any = None,
) -> dict[str, Any]:
    """Run one trial and write its report; returns the ``--json`` object (see JSON_KEYS).
    ``world``: a prepared ``sim_devices.world.World`` (e.g. another arm) instead of a new one;
    ``world_config``: a ``sim_devices.params.WorldConfig`` for a new one (default: the
    simulator's defaults)."""
    cfg = config if isinstance(config, WorkflowConfig) else load_config(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if world is None and world_config is not None:
        from sim_devices.world import World  # the runtime builds the sim; the workflow never does

        world = World(scenario, seed, config=world_config)
    trial = LockstepTrial(
        scenario,
        seed,
        config=cfg,
        runtime=runtime,
        log_path=out / "trial.lcmlog",
        progress=progress,
        world=world,
    )
    try:
        result = trial.run()
    finally:
        trial.close()
    wall = time.perf_counter() - t0
    verdict = result.verdict
    extra = {
        "sim_time_s": round(result.sim_time_s, 3),
        "phase_wall_s": {k: round(v, 3) for k, v in result.phase_wall_s.items()},
        "phase_sim_s": {k: round(v, 3) for k, v in result.phase_sim_s.items()},
        "vision_frames": result.vision_frames,
        "vision_palpation_hz": trial.rt.vision_palpation_hz,
        "vision_monitor_hz": trial.rt.vision_monitor_hz,
        "trip_reason": result.supervisor.trip_reason,
        "specimen": verdict.get("specimen", "egg"),
        "membrane_damaged": verdict.get("membrane_damaged"),
        "dura_damaged": verdict.get("dura_damaged"),  # mouse skull only (None on an egg)
        "brain_compressed": verdict.get("brain_compressed"),
        "removable": verdict.get("removable"),
        "true_average_completion": verdict.get("average_completion"),
        # What still holds the flap, and the deepest cut past the bone (the scorer's truth).
        "bridges": [{k: round(v, 3) for k, v in b.items()} for b in verdict.get("bridges", [])],
        "max_cut_past_bone_mm": verdict.get("membrane_max_cut_mm"),
        "world_events": verdict.get("events", []),
        "strategy": cfg.palpation.strategy,
    }
    presses = [press_dict(p) for p in result.supervisor.presses]
    summary = write_report(
        out / "trial.lcmlog",
        out,
        scenario=scenario,
        seed=seed,
        verdict=verdict,
        wall_time_s=wall,
        extra=extra,
        notes=result.notes,
        plots=plots,
        force_limit_n=cfg.palpation.force_limit_n,
        presses=presses,
    )
    d = summary.to_dict()
    obj = {k: d[k] for k in JSON_KEYS}
    obj.update(
        {
            "case": d.get("case"),
            "palpation_share": d["palpation_share"],
            "drilling_cycles": d["drilling_cycles"],
            "max_palpation_force_n": d["max_palpation_force_n"],
            "max_touch_force_n": d["max_touch_force_n"],
            "message": d["message"],
            "presses": d["presses"],
            "report": str(out / "report.md"),
            "log": str(out / "trial.lcmlog"),
            **extra,
        }
    )
    return obj
