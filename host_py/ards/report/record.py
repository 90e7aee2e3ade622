"""A trial's recorded messages, read back from its LCM event log.

The log holds every channel (the lockstep runtime writes it as it runs; on the rig it is
``lcm-logger``'s file). ``TrialRecord.load(path)`` decodes the channels a report needs into numpy
columns. Channel names may carry a suffix (``--channel-suffix``); it is stripped.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ards import channels
from ards.auth import read_log

# What a report reads. ARM_STATE and ARM_COMMAND stay in the log for replay but are not decoded.
REPORT_CHANNELS = (
    channels.FORCE,
    channels.DEFLECTION,
    channels.WORKFLOW,
    channels.COMPLETION,
    channels.TRAJECTORY,
)


@dataclass
class TrialRecord:
    force_t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # s
    force_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    deflection_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    deflection_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))  # dD, NaN if invalid
    deflection_threshold_mm: float = 0.12
    workflow: list[Any] = field(default_factory=list)  # workflow_state_t, in order
    completion: list[Any] = field(default_factory=list)
    trajectory: list[Any] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)  # events per channel in the log

    @classmethod
    def load(cls, path: str | Path, suffix: str = "", key: bytes | None = None) -> TrialRecord:
        """``key``: keep only authenticated messages with a good tag (ards.auth.read_log)."""
        counts: dict[str, int] = defaultdict(int)
        raw: dict[str, list[bytes]] = defaultdict(list)
        for _, name, data in read_log(path, suffix, key):
            counts[name] += 1
            if name in REPORT_CHANNELS:
                raw[name].append(data)
        return cls.from_raw(raw, dict(counts))

    @classmethod
    def from_raw(cls, raw: dict[str, list[bytes]], counts: dict[str, int]) -> TrialRecord:
        def decode(ch: str) -> list[Any]:
            klass = channels.channel(ch).msg_class
            return [klass.decode(d) for d in raw.get(ch, [])]

        rec = cls(counts=counts)
        force = decode(channels.FORCE)
        rec.force_t = np.array([m.utime for m in force], dtype=float) / 1e6
        rec.force_n = np.array([m.force_n for m in force], dtype=float)
        defl = decode(channels.DEFLECTION)
        invalid = channels.message_class("deflection_t").STATE_INVALID
        rec.deflection_t = np.array([m.utime_frame for m in defl], dtype=float) / 1e6
        rec.deflection_mm = np.array(
            [m.d_mean_mm if m.state != invalid else np.nan for m in defl], dtype=float
        )
        if defl:
            rec.deflection_threshold_mm = float(defl[-1].threshold_mm)
        rec.workflow = decode(channels.WORKFLOW)
        rec.completion = decode(channels.COMPLETION)
        rec.trajectory = decode(channels.TRAJECTORY)
        return rec
