"""Frame recording: the lockstep trial's vision process saves its baselines and processed
frames as `ards vision --record` does, and `replay_detector` re-runs them to the logged dD;
a changed frame shows as a difference. (The same through `ards up --sim --record-frames` is
tests/hil/test_rig_hil.py, `make test-rig`.)"""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest
from ards.rig.replay import ReplayReport, read_events, replay_detector
from ards.runtime.lockstep import LockstepConfig, LockstepTrial
from ards.services.frame_record import FrameRecorder, recorded_pairs


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, object]:
    out = tmp_path_factory.mktemp("record")
    frames = out / "frames"
    # 40 simulated seconds of the exception monitor (1 Hz): the baseline and ~35 frames.
    trial = LockstepTrial(
        "detachable",
        1,
        runtime=LockstepConfig(max_sim_time_s=40.0),
        log_path=out / "trial.lcmlog",
        record_frames=frames,
        record_every=2,
    )
    try:
        trial.run()
    finally:
        trial.close()
    return out / "trial.lcmlog", frames, trial.detector_config


def test_recorded_frames_replay_to_the_logged_deflection(recorded) -> None:
    log, frames, config = recorded
    pairs = list(recorded_pairs(frames))
    assert (frames / "mscs.yaml").is_file()
    assert [p.kind for p in pairs][:1] == ["baseline"] and len(pairs) >= 6
    report = ReplayReport()
    replay_detector(read_events(log, ""), frames, report, detector_config=config)
    assert report.detector_frames == len(pairs) - 1  # every saved frame has its DEFLECTION
    assert report.detector_state_mismatches == 0
    assert report.detector_max_diff_mm is not None and report.detector_max_diff_mm < 1e-9


def test_a_changed_frame_or_baseline_shows_as_a_difference(recorded, tmp_path: Path) -> None:
    log, frames, config = recorded
    copy = tmp_path / "frames"
    copy.mkdir()
    for f in frames.iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    baseline = next(p for p in recorded_pairs(copy) if p.kind == "baseline")
    left, _ = baseline.load()
    cv2.imwrite(str(baseline.left), cv2.GaussianBlur(left, (9, 9), 3.0))  # another reference
    report = ReplayReport()
    replay_detector(read_events(log, ""), copy, report, detector_config=config)
    assert report.detector_frames > 0 and report.detector_max_diff_mm > 1e-3


def test_the_recorder_saves_every_nth_processed_frame_by_its_counter(tmp_path: Path) -> None:
    import numpy as np

    class Frame:
        def __init__(self, seq: int) -> None:
            self.seq, self.left, self.right = seq, np.full((4, 4, 3), seq, np.uint8), None
            self.right = self.left.copy()

    config = tmp_path / "mine.toml"
    config.write_text("[classifier]\nthreshold_mm = 0.2\n")
    rec = FrameRecorder(tmp_path, every=3, detector_config=config)
    assert (tmp_path / "detector.toml").read_text() == config.read_text()  # replay's default
    rec.baseline(Frame(5))
    for seq in range(6, 16):
        rec.processed(Frame(seq))
    pairs = list(recorded_pairs(tmp_path))
    assert [(p.kind, p.seq) for p in pairs] == [
        ("baseline", 5), ("frame", 8), ("frame", 11), ("frame", 14)
    ]  # fmt: skip
    assert int(pairs[1].load()[1][0, 0, 0]) == 8
    with pytest.raises(ValueError, match="must be >= 1"):
        FrameRecorder(tmp_path, every=0)
