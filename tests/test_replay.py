"""`ards replay`: a recorded run replays to the same decisions; a changed rule is caught."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

from ards.rig.replay import read_events, replay_workflow
from ards.runtime.recorder import EventLogRecorder
from workflow_fakes import FakeEgg, FakeRig, fast_config


def record_fake_trial(path: Path):
    cfg = fast_config()
    rig = FakeRig(cfg, FakeEgg(initial_fraction=1.0))  # cut through: palpation finds it free
    recorder = EventLogRecorder(rig.bus, path, rig.clock)
    outcome = rig.run_trial(300.0)
    rig.run(0.5)
    recorder.close()
    return cfg, outcome


def test_replay_same_decisions_and_a_changed_rule_differs(tmp_path: Path) -> None:
    log = tmp_path / "trial.lcmlog"
    cfg, outcome = record_fake_trial(log)
    assert outcome == "done"
    events = read_events(log, "")
    same = replay_workflow(events, copy.deepcopy(cfg), step_hz=500.0)  # FakeRig steps every 2 ms
    assert same.same_decisions, same.to_dict()
    phases = [d.what.split()[0] for d in same.recorded if d.kind == "phase"]
    assert phases[0] == "baseline" and "palpation" in phases and phases[-1] == "done"
    assert same.max_time_shift_s < 0.01

    strict = copy.deepcopy(cfg)
    strict.palpation.depth_threshold_mm = 5.0  # nothing deflects that far: never detachable
    diff = replay_workflow(events, strict, step_hz=500.0)
    assert not diff.same_decisions
    i = diff.first_difference
    assert "palpation" in diff.recorded[i - 1].what or "palpation" in diff.recorded[i].what


def test_a_log_stamped_on_another_clock_replays_the_same(tmp_path: Path) -> None:
    """On the rig lcm-logger stamps events with the wall clock while the processes stamp their
    messages with the monotonic clock; the replay runs on the supervisor's clock all the same."""
    log = tmp_path / "trial.lcmlog"
    cfg, _ = record_fake_trial(log)
    wall_minus_monotonic_us = 1_765_000_000_000_000 + 12_345  # a 2025 epoch against ~100 s uptime
    events = [(ts + wall_minus_monotonic_us, ch, d) for ts, ch, d in read_events(log, "")]
    same = replay_workflow(events, copy.deepcopy(cfg), step_hz=500.0)
    assert same.same_decisions, same.to_dict()
    assert same.max_time_shift_s < 0.01


def test_replay_cli_json(tmp_path: Path) -> None:
    log = tmp_path / "trial.lcmlog"
    record_fake_trial(log)
    out = subprocess.run(
        [sys.executable, "-m", "ards", "replay", str(log), "--json", "--step-hz", "500"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    data = json.loads(out.stdout)
    assert "decisions" in data and data["decisions"] > 3
    # The CLI uses the default (paper) config, not the fast test one: its timings differ, so its
    # decisions may too; the JSON must still say where, and exit 0 only when they agree.
    assert out.returncode == (0 if data["same_decisions"] else 1)
    bad = subprocess.run(
        [sys.executable, "-m", "ards", "replay", str(tmp_path / "none.lcmlog")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "does not exist" in bad.stderr
