"""The autonomous drilling workflow: the pure phase machine, the supervisor core, Safe Palpation,
the safety monitor and the one TOML config."""

from __future__ import annotations

from ards.workflow.config import (
    WorkflowConfig,
    default_config_path,
    load_config,
    load_profile,
    profile_names,
)
from ards.workflow.machine import Event, EventKind, Phase, Rules, WorkflowState, transition
from ards.workflow.supervisor import PressResult, Supervisor

__all__ = [
    "Event",
    "EventKind",
    "Phase",
    "PressResult",
    "Rules",
    "Supervisor",
    "WorkflowConfig",
    "WorkflowState",
    "default_config_path",
    "load_config",
    "load_profile",
    "profile_names",
    "transition",
]
