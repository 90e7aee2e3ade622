"""The paper's Table 1 layout, for one trial or a campaign, and the campaign's four cases; the
campaign (or a sweep's cells) side by side with the paper, with 95 % Wilson intervals on the
ratios."""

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
    # The counts behind the ratios (11 of 12 successful, 9 detachable), for their intervals.
    "successful_count": 11,
    "detachable_count": 9,
    "case_counts": {"1": 8, "2": 1, "3": 3, "4": 0},
}
# The mouse results of the seed paper's group, the anchors of a skull campaign (refs: the
# comparison table of /work/shared/refs/specimens-and-anchors.md). Only what the papers state.
MOUSE_ANCHORS: list[tuple[str, dict[str, Any]]] = [
    (
        "force-aware ARDS, mice (arXiv 2406.14135)",
        {
            "trials": 20,
            "successful_count": 14,
            "successful_known": 20,
            "mean_total_time_s": 9.3 * 60,  # 9.3 min
        },
    ),
    (
        "autonomous milling, mice (arXiv 2503.04038)",
        {
            "trials": None,  # not given in the abstract
            "successful_ratio": 0.857,
            "mean_milling_time_s": 2.1 * 60,  # 2.1 min of milling (not the whole trial)
        },
    ),
]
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


def ratio_ci(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of k successes in n trials (good at small n and at 0 or n)."""
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def _pct_ci(k: int, n: int) -> str:
    """``91.7 % [64.6, 98.5]``: the ratio and its 95 % interval."""
    if n == 0:
        return "–"
    lo, hi = ratio_ci(k, n)
    return f"{100 * k / n:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def press_peaks(s: TrialSummary, result: str) -> list[float]:
    """The peak force of each press of the trial judged ``result`` (detachable: free;
    non_detachable: attached)."""
    return [
        float(p["peak_force_n"])
        for p in s.presses
        if p.get("result") == result and p.get("peak_force_n") is not None
    ]


def _peaks(values: list[float]) -> str:
    return " ".join(f"{v:.2f}" for v in values) or "–"


def trial_table(summaries: list[TrialSummary]) -> str:
    """Markdown in the layout of Table 1: No., Successful, Detachable, Time total / palpation;
    then the palpation rule and each press's peak force (N), attached and free."""
    lines = [
        "| No. | Scenario | Seed | Outcome | Successful | Detachable | Total (s) | Palpation (s) "
        "| Rule | Press peaks, attached (N) | Press peaks, free (N) |",
        "|---:|---|---:|---|:---:|:---:|---:|---:|---|---|---|",
    ]
    for i, s in enumerate(summaries, 1):
        lines.append(
            f"| {i} | {s.scenario} | {s.seed} | {s.outcome} | {mark(s.successful)} | "
            f"{mark(s.detachable)} | {s.total_time_s:.0f} | "
            f"{s.palpation_time_s:.0f} ({_pct(s.palpation_share)}) | "
            f"{s.extra.get('strategy', '–')} | {_peaks(press_peaks(s, 'non_detachable'))} | "
            f"{_peaks(press_peaks(s, 'detachable'))} |"
        )
    if len(summaries) > 1:
        c = campaign_figures(summaries)
        lines.append(
            f"| Avg. | | | | {_pct(c['successful_ratio'])} | {_pct(c['detachable_ratio'])} | "
            f"{c['mean_total_time_s']:.0f} | {c['mean_palpation_time_s']:.0f} "
            f"({_pct(c['palpation_share'])}) | | {_num(c['max_attached_press_force_n'])} max | "
            f"{_num(c['max_free_press_force_n'])} max |"
        )
    return "\n".join(lines)


def _num(v: float | None) -> str:
    return "–" if v is None else f"{v:.2f}"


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
    attached = [v for s in summaries for v in press_peaks(s, "non_detachable")]
    free = [v for s in summaries for v in press_peaks(s, "detachable")]
    strategies = sorted({str(s.extra["strategy"]) for s in summaries if "strategy" in s.extra})
    return {
        "trials": n,
        "successful_count": sum(known_s),
        "successful_known": len(known_s),
        "detachable_count": sum(known_d),
        "detachable_known": len(known_d),
        "successful_ratio": sum(known_s) / len(known_s) if known_s else 0.0,
        "detachable_ratio": sum(known_d) / len(known_d) if known_d else 0.0,
        "mean_total_time_s": round(total, 1),
        "mean_palpation_time_s": round(palp, 1),
        "palpation_share": round(palp / total, 4) if total > 0 else 0.0,
        "cases": {k: (v / n if n else 0.0) for k, v in counts.items()},
        "case_counts": counts,
        "outcomes": outcomes,
        # The peaks over the campaign: a touch-off's (bound 0.15 N) and a press's (0.40 N).
        "max_touch_force_n": max((s.max_touch_force_n for s in summaries), default=0.0),
        "max_palpation_force_n": max((s.max_palpation_force_n for s in summaries), default=0.0),
        # Each press's peak, by how it was judged (the stiffness rule's goal: attached <= 0.20 N).
        "strategy": ", ".join(strategies),
        "attached_presses": len(attached),
        "free_presses": len(free),
        "max_attached_press_force_n": max(attached) if attached else None,
        "mean_attached_press_force_n": sum(attached) / len(attached) if attached else None,
        "max_free_press_force_n": max(free) if free else None,
        "mean_free_press_force_n": sum(free) / len(free) if free else None,
        "mean_peak_press_force_n": (
            round(sum(s.max_palpation_force_n for s in summaries) / n, 4) if n else 0.0
        ),
    }


def comparison_table(figures: dict[str, Any]) -> str:
    """The campaign side by side with the paper's figures."""
    return sweep_table([("this campaign", figures)])


def sweep_table(columns: list[tuple[str, dict[str, Any]]]) -> str:
    """Campaigns (a sweep's cells: name and ``campaign_figures``) side by side, the paper last
    (for mouse skulls, figures with ``specimen = "mouse-skull"``: the group's mouse results and
    a "dura damaged" row); ratios with their 95 % Wilson intervals, "–" where a reference does
    not state a figure."""
    skull = any(f.get("specimen") == "mouse-skull" for _, f in columns)
    if skull:
        cols = [*columns, *MOUSE_ANCHORS]
    else:
        paper = {
            **PAPER,
            "successful_known": PAPER["trials"],
            "detachable_known": PAPER["trials"],
            "strategy": "deflection",
        }
        cols = [*columns, ("the paper", paper)]

    def ratios(f: dict[str, Any], what: str) -> str:
        if f"{what}_count" in f and f.get(f"{what}_known") is not None:
            return _pct_ci(f[f"{what}_count"], f[f"{what}_known"])
        return _pct(f[f"{what}_ratio"]) if f"{what}_ratio" in f else "–"

    def case(f: dict[str, Any], k: str) -> str:
        return _pct_ci(f["case_counts"][k], f["trials"]) if "case_counts" in f else "–"

    def times(f: dict[str, Any]) -> tuple[str, str]:
        if not f.get("trials"):
            return "–", "–"
        palp = (
            f"{f['mean_palpation_time_s']:.0f} s ({_pct(f['palpation_share'])})"
            if "mean_palpation_time_s" in f
            else "–"
        )
        return f"{f['mean_total_time_s']:.0f} s", palp

    def milling(f: dict[str, Any]) -> str:
        return f"{f['mean_milling_time_s']:.0f} s" if "mean_milling_time_s" in f else "–"

    def press(f: dict[str, Any], what: str) -> str:
        if f.get(f"max_{what}_press_force_n") is None:
            return "–"
        return (
            f"{f[f'max_{what}_press_force_n']:.3f} N (mean {f[f'mean_{what}_press_force_n']:.3f}, "
            f"{f[f'{what}_presses']} presses)"
        )

    rows = [
        ["palpation rule", *(str(f.get("strategy") or "–") for _, f in cols)],
        ["successful", *(ratios(f, "successful") for _, f in cols)],
        ["detachable", *(ratios(f, "detachable") for _, f in cols)],
    ]
    if skull:
        rows.append(["dura damaged", *(ratios(f, "dura_damaged") for _, f in cols)])
    rows += [
        ["mean total time", *(times(f)[0] for _, f in cols)],
        ["mean palpation time (share)", *(times(f)[1] for _, f in cols)],
    ]
    if skull:
        rows.append(["milling time (anchor)", *(milling(f) for _, f in cols)])
    for k, name in CASE_NAMES.items():
        rows.append([f"case {k}: {name}", *(case(f, str(k)) for _, f in cols)])
    for key, name in (
        ("max_touch_force_n", "peak touch-off force"),
        ("max_palpation_force_n", "peak press force"),
        ("mean_peak_press_force_n", "peak press force, mean over trials"),
    ):
        if key == "mean_peak_press_force_n" and not any(key in f for _, f in columns):
            continue
        rows.append([name, *(f"{f[key]:.3f} N" if key in f else "–" for _, f in cols)])
    rows.append(["peak force of an attached press", *(press(f, "attached") for _, f in cols)])
    rows.append(["peak force of a free press", *(press(f, "free") for _, f in cols)])
    if any(f.get("errors") for _, f in columns):
        rows.append(["errors (not in the ratios)", *(str(f.get("errors", 0)) for _, f in cols)])
        rows[-1][-1] = ""

    def head(name: str, n: int | None) -> str:
        return name if n is None else f"{name} ({n} trial{'' if n == 1 else 's'})"

    heads = [head(name, f.get("trials")) for name, f in cols]
    lines = ["| | " + " | ".join(heads) + " |", "|---|" + "---:|" * len(cols)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
