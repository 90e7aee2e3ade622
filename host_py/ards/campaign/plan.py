"""What a campaign runs: cells (a parameter set on a population), each a list of egg seeds with
its workflow and world configs resolved to plain data, and one job per trial.

The plan is stored with the results (``ards.campaign.store``), so ``--resume`` runs exactly what
the first run planned even if the defaults in the code have changed since: every job carries its
whole resolved config, and its hash is what the store keeps beside each row.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ards.config import ConfigError, from_mapping, merge_tables, to_mapping

# The only specimen profile and palpation strategy today; every row of the store names them so
# that campaigns over mouse skulls or other strategies fit the same store later.
SPECIMEN = "egg"
STRATEGY = "deflection"
DEFAULT_MAX_SIM_TIME_S = 8000.0
DEFAULT_MONITOR_HZ = 1.0


def _hash(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=list)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class TrialJob:
    """One trial, as plain data: everything a worker needs (it has only the installed package)."""

    key: str  # unique in the campaign: "PARAMS/POPULATION/NNN"
    cell: str
    param_set: str
    population: str
    index: int  # 1-based within its cell
    seed: int
    scenario: str
    workflow: dict[str, Any]
    world: dict[str, Any]
    monitor_hz: float
    max_sim_time_s: float
    plots: bool
    out: str  # the report directory the client asks for (the worker falls back if it cannot)
    plan_id: str
    config_hash: str
    specimen: str = SPECIMEN
    strategy: str = STRATEGY


@dataclass
class Cell:
    name: str  # as the tables show it
    param_set: str
    population: str
    scenario: str
    seeds: list[int]
    workflow: dict[str, Any]  # the resolved WorkflowConfig (to_mapping)
    world: dict[str, Any]  # the resolved WorldConfig (to_mapping)
    specimen: str = SPECIMEN
    strategy: str = STRATEGY


@dataclass
class Plan:
    cells: list[Cell]
    out: str  # absolute campaign directory
    monitor_hz: float = DEFAULT_MONITOR_HZ
    max_sim_time_s: float = DEFAULT_MAX_SIM_TIME_S
    plots: bool = True
    title: str = ""
    id: str = field(default_factory=lambda: uuid.uuid4().hex[:12])

    def config_hash(self, cell: Cell) -> str:
        """Everything that decides a trial's result except its seed."""
        return _hash(
            {
                "scenario": cell.scenario,
                "workflow": cell.workflow,
                "world": cell.world,
                "specimen": cell.specimen,
                "strategy": cell.strategy,
                "monitor_hz": self.monitor_hz,
                "max_sim_time_s": self.max_sim_time_s,
            }
        )

    def trial_dir(self, cell: Cell, index: int, seed: int) -> Path:
        base = Path(self.out)
        if len(self.cells) > 1:
            base = base / f"{cell.param_set}--{cell.population}"
        return base / f"trial-{index:02d}-seed{seed}"

    def jobs(self) -> list[TrialJob]:
        out = []
        for cell in self.cells:
            h = self.config_hash(cell)
            for i, seed in enumerate(cell.seeds, 1):
                out.append(
                    TrialJob(
                        key=f"{cell.param_set}/{cell.population}/{i:03d}",
                        cell=cell.name,
                        param_set=cell.param_set,
                        population=cell.population,
                        index=i,
                        seed=seed,
                        scenario=cell.scenario,
                        workflow=cell.workflow,
                        world=cell.world,
                        monitor_hz=self.monitor_hz,
                        max_sim_time_s=self.max_sim_time_s,
                        plots=self.plots,
                        out=str(self.trial_dir(cell, i, seed)),
                        plan_id=self.id,
                        config_hash=h,
                        specimen=cell.specimen,
                        strategy=cell.strategy,
                    )
                )
        return out

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True, default=list)

    @classmethod
    def from_json(cls, text: str) -> Plan:
        d = json.loads(text)
        d["cells"] = [Cell(**c) for c in d["cells"]]
        return cls(**d)


def with_strategy(workflow: dict[str, Any], strategy: str | None) -> tuple[dict[str, Any], str]:
    """The resolved workflow with ``--strategy`` over its palpation.strategy, and the strategy
    the cell runs (the store's column)."""
    if strategy is not None:
        workflow = merge_tables(workflow, {"palpation": {"strategy": strategy}})
    return workflow, str(workflow.get("palpation", {}).get("strategy", STRATEGY))


def population_seeds(seed: int, trials: int) -> list[int]:
    from sim_devices.scenarios.catalog import population

    return [s.seed for s in population(seed, trials)]


def _world(overrides: dict[str, Any], where: str) -> dict[str, Any]:
    from sim_devices.params import WorldConfig

    return to_mapping(from_mapping(WorldConfig, overrides, where))


def _base_workflow(config: str | Path | None) -> dict[str, Any]:
    """The --config file as raw TOML (a sweep's parameter sets override it key by key)."""
    from ards.workflow import load_config

    load_config(config)  # its own errors first, naming the file
    return tomllib.loads(Path(config).read_text()) if config else {}


def specimen_world(
    specimen: str, overrides: dict[str, Any] | None = None, where: str = "world"
) -> dict[str, Any]:
    """The resolved world of a specimen's profile (``sim_devices.profiles``) with overrides."""
    from sim_devices import profiles

    return to_mapping(profiles.load(specimen, overrides, where))


def single_plan(
    *,
    seed: int,
    trials: int,
    config: str | Path | None,
    out: str | Path,
    monitor_hz: float = DEFAULT_MONITOR_HZ,
    max_sim_time_s: float = DEFAULT_MAX_SIM_TIME_S,
    plots: bool = True,
    scenario: str = "population",
    strategy: str | None = None,
    specimen: str = SPECIMEN,
    world_config: str | Path | None = None,
) -> Plan:
    """``ards campaign --trials N --seed S [--specimen NAME]``: one cell, the population drawn
    from the seed; the specimen's two profiles (the world's, and the workflow's unless
    ``config`` is given), ``world_config`` a TOML of world overrides over the profile."""
    from ards.config import read_toml
    from ards.workflow import load_config, load_profile

    workflow, strat = with_strategy(
        to_mapping(load_config(config) if config else load_profile(specimen)), strategy
    )
    over = read_toml(world_config) if world_config else None
    cell = Cell(
        name="this campaign",
        param_set="default",
        population="eggs" if specimen == "egg" else specimen,
        scenario=scenario,
        seeds=population_seeds(seed, trials),
        workflow=workflow,
        world=specimen_world(specimen, over, str(world_config or "world")),
        specimen=specimen,
        strategy=strat,
    )
    title = f"{trials} simulated trials (population seed {seed})"
    if specimen != SPECIMEN:
        title = f"{trials} simulated {specimen} trials (population seed {seed})"
    return Plan(
        [cell],
        str(Path(out).resolve()),
        monitor_hz=monitor_hz,
        max_sim_time_s=max_sim_time_s,
        plots=plots,
        title=title,
    )


def plan_from_sweep(
    path: str | Path,
    *,
    config: str | Path | None,
    out: str | Path,
    monitor_hz: float | None = None,
    max_sim_time_s: float | None = None,
    plots: bool = True,
    strategy: str | None = None,
    specimen: str = SPECIMEN,
) -> Plan:
    """Every parameter set of the sweep on every population; CLI values win over [campaign]
    (``strategy``: every cell's palpation.strategy). ``specimen``: the parameter sets override
    its workflow profile (unless ``config`` is given), the populations' world its world profile."""
    from ards.campaign.sweep import PopulationSpec, load_sweep
    from ards.workflow import WorkflowConfig, load_profile
    from sim_devices.scenarios.catalog import SCENARIOS

    sweep = load_sweep(path)
    base = _base_workflow(config) if config else to_mapping(load_profile(specimen))
    params = sweep.params or {"default": {}}
    pops = sweep.populations or {"eggs": PopulationSpec()}
    cells = []
    try:
        resolved = {
            name: to_mapping(
                from_mapping(WorkflowConfig, merge_tables(base, over), f"params.{name}")
            )
            for name, over in params.items()
        }
        for pname, spec in pops.items():
            where = f"populations.{pname}"
            if spec.scenario not in SCENARIOS:
                raise ConfigError(
                    f"{where}.scenario = {spec.scenario!r}: one of {', '.join(SCENARIOS)}"
                )
            world = (
                _world(spec.world, f"{where}.world")  # names a bad field as populations.P.world.F
                if specimen == SPECIMEN
                else specimen_world(specimen, spec.world, f"{where}.world")
            )
            seeds = list(spec.seeds) if spec.seeds else population_seeds(spec.seed, spec.trials)
            for name, resolved_workflow in resolved.items():
                workflow, strat = with_strategy(resolved_workflow, strategy)
                if len(params) == 1 and len(pops) == 1:
                    label = "this campaign"
                elif len(params) == 1:
                    label = pname
                elif len(pops) == 1:
                    label = name
                else:
                    label = f"{name} / {pname}"
                cells.append(
                    Cell(
                        label,
                        name,
                        pname,
                        spec.scenario,
                        seeds,
                        workflow,
                        world,
                        specimen=specimen,
                        strategy=strat,
                    )
                )
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    c = sweep.campaign
    return Plan(
        cells,
        str(Path(out).resolve()),
        monitor_hz=monitor_hz if monitor_hz is not None else c.monitor_hz or DEFAULT_MONITOR_HZ,
        max_sim_time_s=max_sim_time_s
        if max_sim_time_s is not None
        else c.max_sim_time_s or DEFAULT_MAX_SIM_TIME_S,
        plots=plots,
        title=c.title or f"sweep {Path(path).name}",
    )
