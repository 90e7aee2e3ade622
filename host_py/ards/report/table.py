"""The paper's Table 1 layout, for one trial or a campaign, and the campaign's four cases."""

from __future__ import annotations

from typing import Any

from ards.report.summary import TrialSummary

# The paper's 12 trials (Table 1 and section 5.3).
PAPER = {
    "trials": 12,
    "successful_ratio": 0.917,
    "detachable_ratio": 0.75,
    "mean_total_time_s": 2052.0,
    "mean_palpation_time_s": 577.0,
    "palpation_share": 0.281,
    "cases": {"1": 0.667, "2": 0.083, "3": 0.25, "4": 0.0},
}
CASE_NAMES = {
    1: "successful and detachable",
    2: "failed but detachable",
    3: "successful but not detachable",
    4: "failed and not detachable",
}


def mark(v: bool | None) -> str:
    return "?" if v is None else ("✓" if v else "×")


def case_of(s: TrialSummary) -> int | None:
    if s.case is not None:
        return int(s.case)
    if s.successful is None or s.detachable is None:
        return None
    return {(True, True): 1, (False, True): 2, (True, False): 3, (False, False): 4}[
        (bool(s.successful), bool(s.detachable))
    ]


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def trial_table(summaries: list[TrialSummary]) -> str:
    """Markdown in the layout of Table 1: No., Successful, Detachable, Time total / palpation."""
    lines = [
        "| No. | Scenario | Seed | Outcome | Successful | Detachable | Total (s) | Palpation (s) |",
        "|---:|---|---:|---|:---:|:---:|---:|---:|",
    ]
    for i, s in enumerate(summaries, 1):
        lines.append(
            f"| {i} | {s.scenario} | {s.seed} | {s.outcome} | {mark(s.successful)} | "
            f"{mark(s.detachable)} | {s.total_time_s:.0f} | "
            f"{s.palpation_time_s:.0f} ({_pct(s.palpation_share)}) |"
        )
    if len(summaries) > 1:
        c = campaign_figures(summaries)
        lines.append(
            f"| Avg. | | | | {_pct(c['successful_ratio'])} | {_pct(c['detachable_ratio'])} | "
            f"{c['mean_total_time_s']:.0f} | {c['mean_palpation_time_s']:.0f} "
            f"({_pct(c['palpation_share'])}) |"
        )
    return "\n".join(lines)


def campaign_figures(summaries: list[TrialSummary]) -> dict[str, Any]:
    n = len(summaries)
    known_s = [s.successful for s in summaries if s.successful is not None]
    known_d = [s.detachable for s in summaries if s.detachable is not None]
    total = sum(s.total_time_s for s in summaries) / n if n else 0.0
    palp = sum(s.palpation_time_s for s in summaries) / n if n else 0.0
    counts = {str(k): 0 for k in CASE_NAMES}
    for s in summaries:
        k = case_of(s)
        if k is not None:
            counts[str(k)] += 1
    outcomes: dict[str, int] = {}
    for s in summaries:
        outcomes[s.outcome] = outcomes.get(s.outcome, 0) + 1
    return {
        "trials": n,
        "successful_ratio": sum(known_s) / len(known_s) if known_s else 0.0,
        "detachable_ratio": sum(known_d) / len(known_d) if known_d else 0.0,
        "mean_total_time_s": round(total, 1),
        "mean_palpation_time_s": round(palp, 1),
        "palpation_share": round(palp / total, 4) if total > 0 else 0.0,
        "cases": {k: (v / n if n else 0.0) for k, v in counts.items()},
        "case_counts": counts,
        "outcomes": outcomes,
    }


def comparison_table(figures: dict[str, Any]) -> str:
    """The campaign side by side with the paper's figures."""
    rows = [
        ("successful", _pct(figures["successful_ratio"]), _pct(PAPER["successful_ratio"])),
        ("detachable", _pct(figures["detachable_ratio"]), _pct(PAPER["detachable_ratio"])),
        (
            "mean total time",
            f"{figures['mean_total_time_s']:.0f} s",
            f"{PAPER['mean_total_time_s']:.0f} s",
        ),
        (
            "mean palpation time (share)",
            f"{figures['mean_palpation_time_s']:.0f} s ({_pct(figures['palpation_share'])})",
            f"{PAPER['mean_palpation_time_s']:.0f} s ({_pct(PAPER['palpation_share'])})",
        ),
    ]
    for k, name in CASE_NAMES.items():
        rows.append(
            (f"case {k}: {name}", _pct(figures["cases"][str(k)]), _pct(PAPER["cases"][str(k)]))
        )
    lines = [
        f"| | this campaign ({figures['trials']} trials) | paper (12 trials) |",
        "|---|---:|---:|",
    ]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)
