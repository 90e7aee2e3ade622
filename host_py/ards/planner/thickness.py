"""The shell's thickness at each sample point, estimated from the drilling history.

The CNN's level is the groove's depth over the local thickness (c = depth / t), and it is
trustworthy below about 80 %; the path's depth below the touched-off surface is known. While a
point is in the trustworthy band, its (level, depth) pairs lie on a line depth = t * c + lag
(the groove lags the path by a roughly constant elastic yield at a steady thrust), so a least
squares line per point gives t as the slope. Neighbouring points are averaged (the shell's
thickness varies smoothly around the path), and the result is clamped to the configured range.

The planner's floor under a point is then its surface minus (t + through margin): deep enough to
cut through that point's shell, not so deep that the burr reaches the membrane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ards.config import ConfigError


@dataclass
class ThicknessEstimateConfig:
    enabled: bool = True
    band: list[float] = field(default_factory=lambda: [0.15, 0.75])  # levels used for the fit
    min_samples: int = field(default=4, metadata={"min": 2})  # per point, within the band
    smooth_points: int = field(default=5, metadata={"min": 1})  # circular moving average
    min_span: float = field(default=0.15, metadata={"min": 0.0})  # level range the samples span

    def validate(self) -> None:
        if len(self.band) != 2 or not 0.0 <= self.band[0] < self.band[1] <= 1.0:
            raise ConfigError(f"thickness.band = {self.band!r}: expected [low, high] in 0..1")


def estimate_thickness(
    levels: NDArray[np.float64],  # (cycles, points)
    depths: NDArray[np.float64],  # (cycles, points), mm below the surface
    cfg: ThicknessEstimateConfig,
) -> NDArray[np.float64]:
    """Per-point thickness (mm), NaN where there are too few samples in the band."""
    c = np.asarray(levels, dtype=float)
    d = np.asarray(depths, dtype=float)
    n = c.shape[1]
    t = np.full(n, np.nan)
    lo, hi = cfg.band
    for i in range(n):
        sel = (c[:, i] >= lo) & (c[:, i] <= hi)
        if sel.sum() < cfg.min_samples or np.ptp(c[sel, i]) < cfg.min_span:
            continue
        slope, _lag = np.polyfit(c[sel, i], d[sel, i], 1)
        if slope > 0:
            t[i] = slope
    if np.all(np.isnan(t)):
        return t
    # Circular moving average over the points that have an estimate.
    k = cfg.smooth_points
    if k > 1:
        vals = np.where(np.isnan(t), 0.0, t)
        cnt = (~np.isnan(t)).astype(float)
        kernel = np.ones(k)
        pad = k // 2
        sv = np.convolve(np.concatenate([vals[-pad:], vals, vals[:pad]]), kernel, "valid")
        sc = np.convolve(np.concatenate([cnt[-pad:], cnt, cnt[:pad]]), kernel, "valid")
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(sc > 0, sv / sc, np.nan)
    return t
