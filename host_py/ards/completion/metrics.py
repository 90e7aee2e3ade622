"""Accuracy by completion band (the model card's table, the tests' criteria)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

BANDS: tuple[tuple[float, float], ...] = (
    (0.0, 0.2),
    (0.2, 0.4),
    (0.4, 0.6),
    (0.6, 0.8),
    (0.8, 1.0),
)
TRUST_LIMIT = 0.8  # the paper trusts the rating below 80 % completion only


def _stats(err: np.ndarray) -> dict[str, float | int]:
    if err.size == 0:
        return {"count": 0, "mae": float("nan"), "bias": float("nan"), "p90_abs": float("nan")}
    return {
        "count": int(err.size),
        "mae": float(np.mean(np.abs(err))),
        "bias": float(np.mean(err)),
        "p90_abs": float(np.percentile(np.abs(err), 90)),
    }


def band_metrics(true: ArrayLike, pred: ArrayLike) -> dict[str, dict[str, float | int]]:
    """MAE, bias (pred - true) and 90th-percentile error overall, below and above 80 %, and
    per band [lo, hi) (the last band includes 1.0)."""
    t = np.asarray(true, dtype=np.float64).ravel()
    p = np.asarray(pred, dtype=np.float64).ravel()
    if t.shape != p.shape:
        raise ValueError(f"true and pred differ in size: {t.size} vs {p.size}")
    err = p - t
    out = {
        "all": _stats(err),
        "below_80": _stats(err[t < TRUST_LIMIT]),
        "above_80": _stats(err[t >= TRUST_LIMIT]),
    }
    for lo, hi in BANDS:
        sel = (t >= lo) & ((t < hi) | (hi >= 1.0))
        out[f"{lo:.1f}-{hi:.1f}"] = _stats(err[sel])
    return out


def format_table(metrics: dict[str, dict[str, float | int]]) -> str:
    """A Markdown table of ``band_metrics``."""
    lines = ["| band | points | MAE | bias | p90 abs |", "|---|---|---|---|---|"]
    for name, m in metrics.items():
        lines.append(
            f"| {name} | {m['count']} | {m['mae']:.3f} | {m['bias']:+.3f} | {m['p90_abs']:.3f} |"
        )
    return "\n".join(lines)
