"""``sweep.toml``: the named parameter sets and populations of a sweep campaign.

    [campaign]                 # optional: title, max_sim_time_s, monitor_hz
    title = "press force x shell thickness"

    [params.paper]             # a parameter set: workflow config overrides (empty: as given)
    [params.soft-press]
    palpation.force_limit_n = 0.30

    [populations.eggs]         # a population: egg seeds and world config overrides
    seed = 0                   # drawn as `ards campaign --seed 0 --trials 12` draws them
    trials = 12
    [populations.thick]
    seeds = [11, 12, 13]       # or the egg seeds themselves
    world.eggs.thickness_mean_mm = [0.38, 0.42]

Every parameter set runs on every population. Errors name the field and its value
(``populations.thick.world.eggs.thickness_min_mm = 'x': expected float``).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ards.config import ConfigError, from_mapping

NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")  # names become directory names


@dataclass
class CampaignSection:
    title: str = ""
    max_sim_time_s: float | None = None  # None: the CLI's (default 8000 s)
    monitor_hz: float | None = None  # None: the CLI's (default 1 Hz)

    def validate(self) -> None:
        for name in ("max_sim_time_s", "monitor_hz"):
            v = getattr(self, name)
            if v is not None and v <= 0:
                raise ConfigError(f"campaign.{name} = {v!r}: must be > 0")


@dataclass
class PopulationSpec:
    seed: int = field(default=0, metadata={"min": 0})  # population seed (as `--seed`)
    trials: int = field(default=12, metadata={"min": 1})  # eggs drawn from `seed`
    seeds: list[int] | None = None  # explicit egg seeds instead of seed + trials
    scenario: str = "population"  # sim_devices scenario of every egg (undrilled campaign eggs)
    world: dict[str, Any] = field(default_factory=dict)  # WorldConfig overrides


@dataclass
class Sweep:
    campaign: CampaignSection
    params: dict[str, dict[str, Any]]  # name -> workflow config overrides (raw TOML tables)
    populations: dict[str, PopulationSpec]


def _check_name(kind: str, name: str) -> None:
    if not NAME.match(name):
        raise ConfigError(
            f"{kind}.{name!r}: a name is letters, digits, '_', '.', '-' (it names a directory)"
        )


def parse_sweep(data: dict[str, Any]) -> Sweep:
    unknown = sorted(set(data) - {"campaign", "params", "populations"})
    if unknown:
        raise ConfigError(
            f"{unknown[0]} = {data[unknown[0]]!r}: unknown section "
            "(known: campaign, params, populations)"
        )
    campaign = from_mapping(CampaignSection, data.get("campaign", {}), "campaign")
    params_raw = data.get("params", {})
    if not isinstance(params_raw, dict):
        raise ConfigError(f"params = {params_raw!r}: expected tables [params.NAME]")
    params: dict[str, dict[str, Any]] = {}
    for name, table in params_raw.items():
        _check_name("params", name)
        if not isinstance(table, dict):
            raise ConfigError(f"params.{name} = {table!r}: expected a table of workflow settings")
        params[name] = table
    pops_raw = data.get("populations", {})
    if not isinstance(pops_raw, dict):
        raise ConfigError(f"populations = {pops_raw!r}: expected tables [populations.NAME]")
    populations: dict[str, PopulationSpec] = {}
    for name, table in pops_raw.items():
        _check_name("populations", name)
        where = f"populations.{name}"
        spec = from_mapping(PopulationSpec, table, where)
        if spec.seeds is not None:
            if "trials" in table or "seed" in table:
                raise ConfigError(
                    f"{where}.seeds = {spec.seeds!r}: give seeds, or seed and trials, not both"
                )
            if not spec.seeds or any(s < 0 for s in spec.seeds):
                raise ConfigError(f"{where}.seeds = {spec.seeds!r}: need seeds >= 0")
        populations[name] = spec
    return Sweep(campaign, params, populations)


def load_sweep(path: str | Path) -> Sweep:
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"sweep file {p} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    try:
        return parse_sweep(data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
