"""Write a trial's report directory: report.md (Table-1 layout, timeline, palpation, plots),
summary.json, and the PNG plots."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ards.report.plots import plot_all, plot_presses
from ards.report.record import TrialRecord
from ards.report.summary import TrialSummary, summarise, timeline
from ards.report.table import trial_table


def damage_lines(extra: dict[str, Any]) -> list[str]:
    """What the scorer says lies damaged under the bone: the egg's membrane, the skull's dura
    and brain (``extra``: the trial's extras; nothing without a verdict)."""
    if extra.get("membrane_damaged") is None:
        return []

    def yn(v: Any) -> str:
        return "?" if v is None else ("yes" if v else "no")

    if extra.get("specimen") == "mouse-skull":
        text = (
            f"Specimen mouse-skull: dura damaged {yn(extra.get('dura_damaged'))}, brain "
            f"compressed {yn(extra.get('brain_compressed'))} (scorer)."
        )
    else:
        text = f"Specimen {extra.get('specimen', 'egg')}: membrane damaged "
        text += f"{yn(extra.get('membrane_damaged'))} (scorer)."
    return [text, ""]


def report_markdown(s: TrialSummary, plots: list[Path], notes: list[str] | None = None) -> str:
    lines = [
        f"# ARDS trial: {s.scenario} (seed {s.seed})",
        "",
        f"Outcome: **{s.outcome}**: {s.message}",
        "",
        trial_table([s]),
        "",
        f"Drilling cycles {s.drilling_cycles}, palpation rounds {s.palpation_rounds}, repeat "
        f"drilling rounds {s.repeat_drilling_rounds}, final average completion "
        f"{100 * s.average_completion:.0f} %, max |Fz| {s.max_force_n:.3f} N (in palpation "
        f"{s.max_palpation_force_n:.3f} N), wall time {s.wall_time_s:.1f} s.",
        "",
        *damage_lines(s.extra),
        "## Phase timeline",
        "",
        "| phase | start (s) | end (s) | duration (s) | message |",
        "|---|---:|---:|---:|---|",
    ]
    for p in s.timeline:
        lines.append(
            f"| {p.phase} | {p.start_s:.1f} | {p.end_s:.1f} | {p.duration_s:.1f} | {p.message} |"
        )
    if s.palpation:
        lines += [
            "",
            "## Palpation",
            "",
            "| round | start (s) | results | detachable |",
            "|---:|---:|---|---:|",
        ]
        for r in s.palpation:
            lines.append(
                f"| {r.round} | {r.start_s:.1f} | {', '.join(r.results)} | {r.detachable} |"
            )
    if s.presses:
        lines += ["", "### Presses", "", *press_table(s.presses)]
    if notes:
        lines += ["", "## Notes", ""] + [f"* {n}" for n in notes]
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p.stem}]({p.name})" for p in plots]
    return "\n".join(lines) + "\n"


def _num(v: Any, fmt: str) -> str:
    return "–" if v is None else format(v, fmt)


def press_table(presses: list[dict[str, Any]]) -> list[str]:
    """Per press: which rule decided, the peak force, the fitted stiffness at the decision."""
    lines = [
        "| round | point (deg) | result | decided by | peak force (N) | tip k (N/mm) | "
        "flap |dD|/F (mm/N) | reason |",
        "|---:|---:|---|---|---:|---:|---:|---|",
    ]
    for p in presses:
        k = f"{_num(p.get('k_tip_n_mm'), '.2f')} ± {_num(p.get('k_tip_sd_n_mm'), '.2f')}"
        c = p.get("c_flap_mm_n")
        c_txt = "–" if c is None else f"{abs(c):.3f} ± {_num(p.get('c_flap_sd_mm_n'), '.3f')}"
        lines.append(
            f"| {p['round']} | {p.get('angle_deg', 0):.0f} | {p['result']} | {p['rule']} | "
            f"{_num(p.get('peak_force_n'), '.3f')} | {k} | {c_txt} | {p.get('reason', '')} |"
        )
    return lines


def write_report(
    log_path: str | Path,
    out_dir: str | Path,
    *,
    scenario: str = "",
    seed: int = 0,
    verdict: dict[str, Any] | None = None,
    wall_time_s: float = 0.0,
    extra: dict[str, Any] | None = None,
    notes: list[str] | None = None,
    plots: bool = True,
    suffix: str = "",
    force_limit_n: float = 0.40,
    key: bytes | None = None,
    presses: list[dict[str, Any]] | None = None,
) -> TrialSummary:
    """``key``: the run's key, so that only its own authenticated messages are reported (another
    rig on the same multicast group is in the logger's file too)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec = TrialRecord.load(log_path, suffix, key)
    s = summarise(
        rec,
        scenario=scenario,
        seed=seed,
        verdict=verdict,
        wall_time_s=wall_time_s,
        extra=extra,
        presses=presses,
    )
    if verdict is not None:
        s.extra.setdefault("verdict", verdict)
    s.extra.setdefault("log_events", rec.counts)
    pngs: list[Path] = []
    if plots:
        spans, t0, _ = timeline(rec)
        pngs = plot_all(rec, spans, t0, out, force_limit_n=force_limit_n)
        if presses:
            pngs.append(plot_presses(presses, out))
    if presses:  # with the samples: what the plot of the presses is drawn from
        (out / "presses.json").write_text(json.dumps(presses) + "\n")
    (out / "summary.json").write_text(json.dumps(s.to_dict(), indent=2, default=str) + "\n")
    (out / "report.md").write_text(report_markdown(s, pngs, notes))
    return s
