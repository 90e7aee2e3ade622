"""The supervisor's force history: the recent FORCE samples by their own sample times, and what
the activities read from them (slope and its error, a drift the noise cannot explain, the zero
of a still tip in the air)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ards.workflow.activity import ActivityError
from ards.workflow.config import WorkflowConfig


class ForceHistory:
    """Mixed into ``Supervisor``, which fills ``_force_hist`` in its FORCE handler."""

    cfg: WorkflowConfig
    force_n: float
    # (sample time, force_n): slopes and means are taken over the samples' own times, which
    # a late or bursty delivery (a loaded host, a network hiccup) does not distort.
    _force_hist: deque[tuple[float, float]]

    def _force_slope(self, window_s: float) -> float:
        """dF/dt over the last ``window_s`` of samples (by their sample times), N/s (0 with
        fewer than 3)."""
        return self._force_trend(window_s)[0]

    def _force_trend(self, window_s: float) -> tuple[float, float]:
        """dF/dt over the last ``window_s`` of samples (by their sample times) and its standard
        error, N/s ((0, inf) with fewer than 3)."""
        if not self._force_hist:
            return 0.0, math.inf
        since = self._force_hist[-1][0] - window_s
        pts = [(t, f) for t, f in self._force_hist if t >= since]
        if len(pts) < 3:
            return 0.0, math.inf
        t = np.array([q[0] for q in pts])
        f = np.array([q[1] for q in pts])
        t = t - t.mean()
        denom = float(t @ t)
        if denom <= 0:
            return 0.0, math.inf
        slope = float(t @ (f - f.mean()) / denom)
        resid = f - f.mean() - slope * t
        se = math.sqrt(float(resid @ resid) / (len(pts) - 2) / denom)
        return slope, se

    def _drifting(self, window_s: float) -> float:
        """The slope of the reading over the window if it is a drift the noise cannot explain
        (beyond ``max_air_drift_n_s`` and 5 standard errors), else 0."""
        slope, se = self._force_trend(window_s)
        if abs(slope) > max(self.cfg.safety.max_air_drift_n_s, 5.0 * se):
            return slope
        return 0.0

    def _force_at(self, t: float) -> float:
        """The force at sample time ``t``, interpolated between the samples around it (NaN
        outside the history: a DEFLECTION frame is paired with the force at its capture)."""
        h = self._force_hist
        if not h or t < h[0][0] or t > h[-1][0]:
            return math.nan
        for i in range(len(h) - 1, -1, -1):  # the frame is recent: search from the end
            t1, f1 = h[i]
            if t1 <= t:
                if i == len(h) - 1 or t1 == t:
                    return f1
                t2, f2 = h[i + 1]
                return f1 + (f2 - f1) * (t - t1) / (t2 - t1) if t2 > t1 else f1
        return math.nan

    def _force_noise(self, window_s: float) -> float:
        """The standard deviation of the force over the last ``window_s`` (0 with < 3)."""
        if not self._force_hist:
            return 0.0
        since = self._force_hist[-1][0] - window_s
        vals = [f for t, f in self._force_hist if t >= since]
        return float(np.std(vals, ddof=1)) if len(vals) >= 3 else 0.0

    def _force_zero(self, window_s: float) -> float:
        """The mean force over the last ``window_s`` of samples (by their sample times)."""
        if not self._force_hist:
            return self.force_n
        since = self._force_hist[-1][0] - window_s
        vals = [f for t, f in self._force_hist if t >= since]
        return float(np.mean(vals)) if vals else self.force_n

    def _still_zero(self, window_s: float, what: str, still_s: float | None = None) -> float:
        """The force zero over the last ``window_s``; a reading that drifts while the tip has
        been still in the air (the last ``still_s``, default the window) beyond
        ``max_air_drift_n_s`` cannot give one: the trial stops."""
        slope = self._drifting(min(window_s, window_s if still_s is None else still_s))
        if slope:
            raise ActivityError(
                f"{what}: the reading drifts by {slope:+.3f} N/s with the tip still in the air "
                f"(zero-drift check, limit {self.cfg.safety.max_air_drift_n_s:g} N/s)"
            )
        return self._force_zero(window_s)

    def _check_air_drift(self, what: str) -> None:
        """Before contact a press's reading cannot fall: pressing only adds force."""
        slope = self._drifting(self.cfg.palpation.zero_window_s)
        if slope < 0:
            raise ActivityError(
                f"{what}: the reading falls by {slope:+.3f} N/s before contact "
                f"(zero-drift check, limit {self.cfg.safety.max_air_drift_n_s:g} N/s)"
            )
