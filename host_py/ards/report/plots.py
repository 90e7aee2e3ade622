"""The trial's PNG plots: force, dD, completion per point over the cycles, the path's z."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ards.report.record import TrialRecord
from ards.report.summary import PhaseSpan

PHASE_COLOURS = {
    "baseline": "#dddddd",
    "drilling": "#cfe3f7",
    "palpation": "#f9d9b0",
    "repeat_drilling": "#d6f0cf",
    "paused": "#eeeeee",
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _shade(ax, spans: list[PhaseSpan]) -> None:
    done = set()
    for s in spans:
        c = PHASE_COLOURS.get(s.phase)
        if c and s.duration_s > 0:
            ax.axvspan(
                s.start_s, s.end_s, color=c, lw=0, label=None if s.phase in done else s.phase
            )
            done.add(s.phase)


def plot_all(
    rec: TrialRecord,
    spans: list[PhaseSpan],
    t0: float,
    out: Path,
    *,
    force_limit_n: float = 0.40,
    max_points: int = 20000,
) -> list[Path]:
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def thin(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Keep the extremes when thinning: a plot of a safety signal must not hide a peak.
        if t.size <= max_points:
            return t, v
        k = int(np.ceil(t.size / (max_points / 2)))
        n = t.size // k * k
        tt = t[:n].reshape(-1, k)
        vv = v[:n].reshape(-1, k)
        hi, lo = vv.argmax(axis=1), vv.argmin(axis=1)
        rows = np.arange(tt.shape[0])
        idx = np.sort(np.column_stack([rows * k + lo, rows * k + hi]).ravel())
        return t[idx], v[idx]

    fig, ax = plt.subplots(figsize=(11, 3.6))
    _shade(ax, spans)
    t, f = thin(rec.force_t - t0, rec.force_n)
    ax.plot(t, f, lw=0.6, color="k")
    ax.axhline(
        force_limit_n, color="r", ls="--", lw=0.8, label=f"palpation limit {force_limit_n} N"
    )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("Fz (N)")
    ax.set_title("Contact force")
    ax.legend(loc="upper left", fontsize=7, ncol=6)
    p = out / "force.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    fig, ax = plt.subplots(figsize=(11, 3.6))
    _shade(ax, spans)
    ok = np.isfinite(rec.deflection_mm)
    ax.plot(rec.deflection_t[ok] - t0, rec.deflection_mm[ok], ".", ms=1.5, color="k")
    th = rec.deflection_threshold_mm
    ax.axhline(th, color="r", ls="--", lw=0.8, label=f"|dD| threshold {th} mm")
    ax.axhline(-th, color="r", ls="--", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("dD (mm)")
    ax.set_title("Deflection dD = mean(inner) - mean(outer) residual")
    ax.legend(loc="upper left", fontsize=7, ncol=6)
    p = out / "deflection.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 3.8), width_ratios=[3, 1])
    if rec.completion:
        lv = np.array([m.level for m in rec.completion])
        cyc = [m.cycle for m in rec.completion]
        im = ax.imshow(
            lv.T,
            aspect="auto",
            origin="lower",
            vmin=0,
            vmax=1,
            cmap="viridis",
            extent=(-0.5, len(cyc) - 0.5, -0.5, lv.shape[1] - 0.5),
        )
        ax.set_xticks(range(len(cyc)), [str(c) for c in cyc], fontsize=6)
        fig.colorbar(im, ax=ax, label="completion")
        ax2.plot(cyc, lv.mean(axis=1), "o-", ms=3)
        ax2.axhline(0.8, color="r", ls="--", lw=0.8)
        ax2.set_ylim(0, 1.02)
    ax.set_xlabel("rated after cycle")
    ax.set_ylabel("sample point")
    ax.set_title("Completion per point")
    ax2.set_xlabel("cycle")
    ax2.set_title("Average")
    p = out / "completion.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    fig, ax = plt.subplots(figsize=(11, 3.8))
    if rec.trajectory:
        cmap = plt.get_cmap("plasma")
        n = len(rec.trajectory)
        for i, m in enumerate(rec.trajectory):
            ang = np.degrees(np.arctan2(m.y_mm, m.x_mm)) % 360
            order = np.argsort(ang)
            ax.plot(
                np.asarray(ang)[order],
                np.asarray(m.z_mm)[order],
                lw=0.7,
                color=cmap(i / max(n - 1, 1)),
            )
        sm = plt.cm.ScalarMappable(
            cmap=cmap, norm=plt.Normalize(rec.trajectory[0].cycle, rec.trajectory[-1].cycle)
        )
        fig.colorbar(sm, ax=ax, label="cycle")
    ax.set_xlabel("angle on the circle (deg, CCW from +x)")
    ax.set_ylabel("z (mm)")
    ax.set_title("The path's z per cycle")
    p = out / "path_z.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


def plot_presses(presses: list[dict[str, Any]], out: Path, *, per_row: int = 4) -> Path:
    """Per press, the force against the tip's travel (every FORCE sample) and against the
    flap's |dD| (every DEFLECTION frame, at the force of its capture time), with the fitted
    stiffness lines at the decision and the decision point marked."""
    plt = _pyplot()
    n = len(presses)
    cols = min(per_row, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for ax, p in zip(axes.ravel(), presses):
        s = np.asarray(p.get("samples") or [], dtype=float).reshape(-1, 3)
        fr = np.asarray(p.get("frames") or [], dtype=float).reshape(-1, 3)
        i = int(p.get("decision_index", -1))
        if s.size:
            x_um = 1e3 * s[:, 1]
            ax.plot(x_um, s[:, 2], ".", ms=2, color="k", label="tip travel")
            k = p.get("k_tip_n_mm")
            if k is not None and 0 <= i < len(s):
                # The fitted line through the decision point, over the samples it remembers.
                xs = x_um[max(0, i + 1 - int(p.get("fit_memory", i + 1))) : i + 1]
                ax.plot(xs, s[i, 2] + k * (xs - x_um[i]) / 1e3, "-", color="tab:blue", lw=1,
                        label=f"k {k:.1f} N/mm")  # fmt: skip
        if fr.size:
            d_um = 1e3 * np.abs(fr[:, 2])
            ax.plot(d_um, fr[:, 1], "o", ms=2.5, mfc="none", color="tab:orange", label="|dD|")
            c = p.get("c_flap_mm_n")
            if c is not None and abs(c) > 1e-9:
                fs = np.linspace(0.0, float(np.nanmax(fr[:, 1])), 2)
                ax.plot(1e3 * abs(c) * fs, fs, "--", color="tab:orange", lw=1,
                        label=f"flap {abs(c):.3f} mm/N")  # fmt: skip
        dec = p.get("decision")
        if dec and dec.get("force_n") is not None and dec.get("travel_mm") is not None:
            ax.plot(1e3 * dec["travel_mm"], dec["force_n"], "*", ms=11, color="r",
                    label=f"decided ({p.get('rule', '')})")  # fmt: skip
        ax.set_title(
            f"round {p['round']} at {p.get('angle_deg', 0):.0f} deg: "
            f"{'free' if p['result'] == 'detachable' else 'attached'}",
            fontsize=8,
        )
        ax.set_xlabel("travel / |dD| (um)", fontsize=7)
        ax.set_ylabel("force (N)", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.legend(fontsize=5, loc="lower right")
    fig.tight_layout()
    path = out / "presses.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
