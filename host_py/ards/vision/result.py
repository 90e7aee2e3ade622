"""One frame's Deflection Detector output, and the detector's states (pure Python: no
compiled core needed to read or write results)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ards_msgs.enums import DeflectionState

# deflection_t.STATE_*, generated from lcm_types/deflection_t.lcm at build time.
STATE_NON_DETACHABLE = DeflectionState.NON_DETACHABLE
STATE_DETACHABLE = DeflectionState.DETACHABLE
STATE_INVALID = DeflectionState.INVALID
STATE_NAMES = {int(s): s.name.lower() for s in DeflectionState}


@dataclass(frozen=True)
class DeflectionResult:
    """One frame's detector output: the fields of ``deflection_t`` plus diagnostics."""

    state: int
    inner_mean_mm: float
    outer_mean_mm: float
    d_mean_mm: float
    threshold_mm: float
    inner_px: int
    outer_px: int
    valid_fraction: float
    processing_ms: float
    reason: str = ""
    restarted: bool = False
    crop: tuple[int, int, int, int] = (0, 0, 0, 0)
    stage_ms: dict[str, float] = field(default_factory=dict)
    # With masks=True (crop-sized): residual mm (NaN invalid), inner/outer masks (uint8 0/255),
    # watershed labels (int32: 1 inner, 2 outer, -1 boundary).
    residual: np.ndarray | None = None
    inner_mask: np.ndarray | None = None
    outer_mask: np.ndarray | None = None
    labels: np.ndarray | None = None

    @property
    def state_name(self) -> str:
        return STATE_NAMES[self.state]

    @property
    def detachable(self) -> bool:
        return self.state == STATE_DETACHABLE

    def to_dict(self) -> dict[str, Any]:
        """Everything but the arrays, for --json and logs."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) or v is None:
                continue
            out[f.name] = list(v) if isinstance(v, tuple) else v
        out["state_name"] = self.state_name
        return out
