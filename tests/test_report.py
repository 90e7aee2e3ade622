"""Trial reports: from an LCM event log (and the scorer's verdict) to Table 1, the timeline, plots
and the JSON summary."""

from __future__ import annotations

import json
from pathlib import Path

import lcm
import pytest
from ards import channels
from ards.channels import message_class
from ards.report import (
    TrialRecord,
    campaign_figures,
    comparison_table,
    summarise,
    trial_table,
    write_report,
)
from ards.report.summary import TrialSummary
from ards.runtime.recorder import EventLogRecorder
from ards.workflow import Phase
from workflow_fakes import FakeEgg, FakeRig

Workflow = message_class("workflow_state_t")
Force = message_class("force_sample_t")
Deflection = message_class("deflection_t")
Completion = message_class("completion_t")

JSON_FIELDS = {
    "scenario",
    "seed",
    "outcome",
    "successful",
    "detachable",
    "total_time_s",
    "palpation_time_s",
    "palpation_rounds",
    "repeat_drilling_rounds",
    "max_force_n",
    "wall_time_s",
}


def write_synthetic_log(path: Path, suffix: str = "") -> None:
    """A trial with known figures: start at 10 s, palpation 40-60 s and 80-90 s, done at 100 s."""
    log = lcm.EventLog(str(path), "w", overwrite=True)

    def put(ch: str, msg) -> None:
        log.write_event(msg.utime, ch + suffix, msg.encode())

    plan = [
        (5.0, Phase.IDLE, 0, 0),
        (10.0, Phase.BASELINE, 0, 0),
        (20.0, Phase.DRILLING, 0, 0),
        (40.0, Phase.PALPATION, 1, 0),
        (60.0, Phase.REPEAT_DRILLING, 1, 1),
        (80.0, Phase.PALPATION, 2, 1),
        (90.0, Phase.DONE, 2, 1),
        (95.0, Phase.DONE, 2, 1),
    ]
    for t, phase, pr, rr in plan:
        m = Workflow()
        m.utime = int(t * 1e6)
        m.phase, m.cycle, m.average_completion = int(phase), 12, 0.83
        m.palpation_round, m.repeat_round = pr, rr
        res = [2, 2, 1, 2] if pr == 1 else [1, 1, 1, 2]
        m.num_palpation_points = 4 if pr else 0
        m.palpation_result = res if pr else []
        m.force_n, m.d_mean_mm, m.message = 0.0, 0.0, f"{phase.name.lower()} at {t}"
        put(channels.WORKFLOW, m)
    for i in range(0, 100 * 128):
        t = i / 128
        f = Force()
        f.utime = f.utime_sample = int(t * 1e6)
        f.seq, f.raw, f.volts, f.status = i, 0, 0.0, 0
        # 0.39 N in palpation, 0.9 N once in drilling, 5 N before the trial (not counted)
        f.force_n = 0.39 if 40 <= t < 60 else (0.9 if i == 30 * 128 else 0.1)
        if i == 2 * 128:
            f.force_n = 5.0
        put(channels.FORCE, f)
    for i in range(100):
        d = Deflection()
        d.utime = d.utime_frame = int(i * 1e6)
        d.frame_seq, d.state, d.d_mean_mm, d.threshold_mm = i, 0, -0.01 * (i % 20), 0.12
        d.inner_mean_mm = d.outer_mean_mm = d.valid_fraction = d.processing_ms = 0.0
        d.inner_px = d.outer_px = 0
        put(channels.DEFLECTION, d)
    for cyc in range(1, 13):
        c = Completion()
        c.utime, c.cycle, c.num_points = int((20 + cyc) * 1e6), cyc, 32
        c.level = [min(1.0, 0.07 * cyc)] * 32
        c.average = c.level[0]
        put(channels.COMPLETION, c)
    log.close()


def test_summary_figures_from_a_known_log(tmp_path: Path) -> None:
    p = tmp_path / "t.lcmlog"
    write_synthetic_log(p, suffix="_x")
    rec = TrialRecord.load(p, suffix="_x")
    assert rec.counts[channels.FORCE] == 12800 and len(rec.workflow) == 8
    s = summarise(rec, scenario="s", seed=3, verdict={"successful": True, "detachable": False})
    assert s.outcome == "done"
    assert s.total_time_s == pytest.approx(80.0)  # 10 s -> 90 s
    assert s.palpation_time_s == pytest.approx(30.0)  # 20 s + 10 s
    assert s.palpation_share == pytest.approx(0.375)
    assert (s.palpation_rounds, s.repeat_drilling_rounds) == (2, 1)
    assert s.max_force_n == pytest.approx(0.9)  # the 5 N before the start is not the trial's
    assert s.max_palpation_force_n == pytest.approx(0.39)
    assert [x.phase for x in s.timeline] == [
        "baseline", "drilling", "palpation", "repeat_drilling", "palpation", "done",
    ]  # fmt: skip
    assert [r.detachable for r in s.palpation] == [1, 3]
    assert s.palpation[1].results == ["detachable"] * 3 + ["non_detachable"]
    d = s.to_dict()
    assert set(d) >= JSON_FIELDS
    assert d["timeline"][2]["duration_s"] == pytest.approx(20.0)
    table = trial_table([s])
    assert "| 1 | s | 3 | done | ✓ | × | 80 | 30 (37.5 %) |" in table


def test_campaign_figures_and_the_four_cases() -> None:
    def trial(ok: bool, det: bool, total: float, palp: float) -> TrialSummary:
        return TrialSummary(
            "population", 0, "done", ok, det, total, palp, palp / total, 1, 0, 5, 0.8,
            0.4, 0.4, 1.0, "",
        )  # fmt: skip

    ts = [
        trial(True, True, 1000, 300),
        trial(False, True, 2000, 500),
        trial(True, False, 3000, 1000),
    ]
    c = campaign_figures(ts)
    assert c["successful_ratio"] == pytest.approx(2 / 3)
    assert c["detachable_ratio"] == pytest.approx(2 / 3)
    assert c["mean_total_time_s"] == pytest.approx(2000.0)
    assert c["palpation_share"] == pytest.approx(600 / 2000)
    assert c["case_counts"] == {"1": 1, "2": 1, "3": 1, "4": 0}
    text = comparison_table(c)
    # 2 of 3 and the paper's 11 of 12, with their 95 % Wilson intervals
    assert "| successful | 66.7 % [20.8, 93.9] | 91.7 % [64.6, 98.5] |" in text
    assert "case 3: successful but not detachable | 33.3 % [6.1, 79.2] | 25.0 % [8.9, 53.2]" in text
    assert "| | this campaign (3 trials) | the paper (12 trials) |" in text
    assert "| Avg. | | | | 66.7 % | 66.7 % | 2000 | 600 (30.0 %) |" in trial_table(ts)


def test_report_of_a_recorded_fake_trial(tmp_path: Path) -> None:
    rig = FakeRig(egg=FakeEgg(initial_fraction=1.0))
    log = tmp_path / "trial.lcmlog"
    with EventLogRecorder(rig.bus, log, rig.clock) as rec:
        assert rig.run_trial(200) == "done"
        rig.run(0.5)
    assert rec.events > 1000
    s = write_report(
        log, tmp_path / "report", scenario="fake", seed=1,
        verdict={"successful": True, "detachable": True, "case": 1}, wall_time_s=0.5,
    )  # fmt: skip
    assert s.outcome == "done" and s.palpation_rounds == 1 and s.repeat_drilling_rounds == 0
    assert s.max_palpation_force_n < 0.40
    spans = {x.phase: x for x in s.timeline}
    assert set(spans) == {"baseline", "palpation", "done"}
    assert s.total_time_s == pytest.approx(rig.clock.t - 100.0 - 0.5, abs=0.02)
    out = tmp_path / "report"
    for name in ("force.png", "deflection.png", "completion.png", "path_z.png"):
        assert (out / name).stat().st_size > 5000, name
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= JSON_FIELDS
    assert summary["extra"]["log_events"]["ARM_STATE"] > 100  # every channel is in the log
    md = (out / "report.md").read_text()
    assert "## Phase timeline" in md and "![force](force.png)" in md
    # the log replays: every event's channel is a registered channel
    names = {ev.channel for ev in lcm.EventLog(str(log), "r")}
    assert names <= set(channels.registry())


def test_report_shows_each_press_with_its_rule_fit_and_decision(tmp_path: Path) -> None:
    from ards.workflow.palpation import press_dict
    from workflow_fakes import fast_config

    cfg = fast_config(palpation={"strategy": "stiffness"})
    rig = FakeRig(cfg=cfg, egg=FakeEgg(initial_fraction=1.0, k_contact=60.0))
    log = tmp_path / "trial.lcmlog"
    with EventLogRecorder(rig.bus, log, rig.clock):
        assert rig.run_trial(200) == "done"
    presses = [press_dict(p) for p in rig.sup.presses]
    s = write_report(
        log, tmp_path / "report", scenario="fake", seed=1, presses=presses,
        verdict={"successful": True, "detachable": True, "case": 1},
        extra={"strategy": "stiffness"},
    )  # fmt: skip
    out = tmp_path / "report"
    assert (out / "presses.png").stat().st_size > 5000
    stored = json.loads((out / "presses.json").read_text())
    assert len(stored) == 4 and all(len(p["samples"]) >= 5 for p in stored)
    assert all(0 <= p["decision_index"] < len(p["samples"]) for p in stored)
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["presses"]) == 4 and "samples" not in summary["presses"][0]
    for p in summary["presses"]:
        assert p["rule"] == "stiffness" and p["result"] == "detachable"
        assert 0 < p["peak_force_n"] < 0.40 and 0 < p["k_tip_n_mm"] < 1.5
    md = (out / "report.md").read_text()
    assert "| round | point (deg) | result | decided by |" in md
    assert md.count("| detachable | stiffness |") == 4
    assert "![presses](presses.png)" in md
    # the campaign's figures: the press peaks by how each press was judged
    c = campaign_figures([s])
    assert c["free_presses"] == 4 and c["attached_presses"] == 0
    assert c["max_free_press_force_n"] == max(p["peak_force_n"] for p in summary["presses"])
    assert c["strategy"] == "stiffness"
    text = comparison_table(c)
    assert "| palpation rule | stiffness | deflection |" in text
    assert "| peak force of an attached press | – | – |" in text
