"""Specimen profiles of the simulated world: one WorldConfig TOML per specimen kind.

``load(name)`` reads ``<name>.toml`` next to this file over the ``WorldConfig`` defaults (its
errors name the field and value). ``egg`` is today's world (``load("egg") == WorldConfig()``);
``mouse-skull`` the skull's physics. Every number in them says where it comes from, or that it
is an assumption and why. The workflow never reads these (they are the simulator's truth); its
own profiles are ``ards.workflow.load_profile``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from ards.config import ConfigError, from_mapping, merge_tables, read_toml, to_mapping

from sim_devices.params import WorldConfig


def names() -> list[str]:
    """The profiles there are (file stems)."""
    root = resources.files(__name__)
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def path(name: str) -> Path:
    if name not in names():
        raise ConfigError(f"specimen = {name!r}: unknown profile (known: {', '.join(names())})")
    return Path(str(resources.files(__name__).joinpath(f"{name}.toml")))


def load(name: str, overrides: dict[str, Any] | None = None, where: str = "") -> WorldConfig:
    """The world of specimen ``name``, with ``overrides`` (a WorldConfig table, e.g. a
    ``--world-config`` file's, errors naming ``where``) over the profile; its ``specimen.name``
    must stay the profile's name."""
    p = path(name)
    try:
        cfg = from_mapping(WorldConfig, read_toml(p))
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    if overrides:
        try:
            cfg = from_mapping(WorldConfig, merge_tables(to_mapping(cfg), overrides))
        except ConfigError as exc:
            raise ConfigError(f"{where or 'world overrides'}: {exc}") from None
    if cfg.specimen.name != name:
        raise ConfigError(
            f"{path(name)}: specimen.name = {cfg.specimen.name!r}: must be the profile's name "
            f"({name!r})"
        )
    return cfg
