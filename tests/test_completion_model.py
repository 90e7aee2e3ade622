"""The shipped completion model under onnxruntime: accuracy on freshly rendered held-out eggs,
the batch contract, and clear errors for a missing or mismatched model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ards.completion import CompletionModelError, CompletionRater, default_model_path
from ards.completion.calibration import sample_points_px
from ards.completion.metrics import band_metrics, format_table
from ards.completion.patches import PatchSpec, extract_patches, to_input
from ards.completion.rater import _parse_metadata, model_metadata

from sim_devices.rendering.labelled_frames import labelled_frames

FIXTURES = Path(__file__).parent / "data" / "completion"
# Dataset seed of the held-out eggs: the shipped model was trained on seed 1 (eggs
# 100000..), see its model card; these eggs (900100000..) were never seen in training.
HELD_OUT_SEED = 9001
HELD_OUT_FRAMES = 24


@pytest.fixture(scope="module")
def rater() -> CompletionRater:
    return CompletionRater()


@pytest.fixture(scope="module")
def held_out(rater: CompletionRater) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """Levels true and rated on fresh 4K frames; points from each egg's calibration."""
    true, pred, frame_avg_err = [], [], []
    for fr in labelled_frames(HELD_OUT_SEED, HELD_OUT_FRAMES, images_per_egg=2):
        levels = rater.rate(fr.image, sample_points_px(fr.calib))
        true.append(fr.levels)
        pred.append(levels)
        frame_avg_err.append(float(levels.mean() - fr.levels.mean()))
    return np.concatenate(true), np.concatenate(pred), frame_avg_err


def test_default_model_is_shipped() -> None:
    path = default_model_path()
    assert path.is_file() and path.suffix == ".onnx"
    assert path.stat().st_size < 4 * 1024 * 1024
    assert (path.parent / "MODEL_CARD.md").is_file()


def test_held_out_accuracy_below_80_percent(held_out, record_property, capsys) -> None:
    true, pred, frame_avg_err = held_out
    m = band_metrics(true, pred)
    with capsys.disabled():  # the figures belong in every test log, passing or not
        print(f"\nheld-out eggs (dataset seed {HELD_OUT_SEED}), shipped model:\n{format_table(m)}")
    record_property("mae_below_80", m["below_80"]["mae"])
    record_property("mae_above_80", m["above_80"]["mae"])
    assert m["below_80"]["count"] >= 300
    assert m["below_80"]["mae"] <= 0.05
    # Above 80 % the rating is known to be weaker (that is what palpation is for): measured and
    # reported, and bounded loosely so a broken model still fails.
    assert m["above_80"]["count"] >= 50
    assert m["above_80"]["mae"] < 0.2
    # The workflow acts on the frame average: it must not be biased below 80 %.
    below = [e for e, t in zip(frame_avg_err, true.reshape(-1, 32).mean(axis=1)) if t < 0.8]
    assert abs(float(np.mean(below))) < 0.03


def test_rating_is_one_batch_per_frame(rater: CompletionRater) -> None:
    fr = next(labelled_frames(HELD_OUT_SEED + 1, 1))
    calls = []
    real = rater._sess

    class Counting:
        def run(self, names, feeds):
            calls.append(feeds["patches"].shape)
            return real.run(names, feeds)

    rater._sess = Counting()
    try:
        levels = rater.rate(fr.image, sample_points_px(fr.calib))
    finally:
        rater._sess = real
    assert calls == [(32, 3, 32, 32)]
    assert levels.shape == (32,) and levels.dtype == np.float64
    assert np.all((levels >= 0) & (levels <= 1))


def test_patch_side_in_mm_from_the_metadata(rater: CompletionRater) -> None:
    """The shipped model states its patch as 0.4 of the egg's r = 4 mm: 1.6 mm. A model written
    now states the side in mm."""
    assert rater.spec == PatchSpec(32, 1.6)
    path = Path("m.onnx")
    assert _parse_metadata(path, model_metadata(PatchSpec(24, 1.2)))[1] == PatchSpec(24, 1.2)
    with pytest.raises(CompletionModelError, match="bad patch metadata"):
        _parse_metadata(path, {**model_metadata(PatchSpec()), "ards.patch_side_mm": "wide"})


def test_bone_at_two_mm_with_the_patch_in_mm(rater: CompletionRater) -> None:
    """Fresh bone frames on a skull's r = 2 mm path (seeds used nowhere else): with the egg's
    1.6 mm patch the shipped model rates them about as well as eggs; with a 0.4 r patch
    (0.8 mm) it rated deep grooves as uncut (model card, "Mouse skull")."""
    true, mm, share = [], [], []
    for fr in labelled_frames(HELD_OUT_SEED + 3, 8, look="bone", path_radius_mm=2.0):
        pts = sample_points_px(fr.calib)
        true.append(fr.levels)
        mm.append(rater.rate(fr.image, pts, fr.calib.radius_mm))
        share.append(rater.rate_patches(extract_patches(fr.image, pts, PatchSpec(32, 0.8), 2.0)))
    t = np.concatenate(true)
    below = t < 0.8
    assert below.sum() > 100
    assert np.abs(np.concatenate(mm) - t)[below].mean() < 0.1
    assert np.abs(np.concatenate(share) - t)[below].mean() > 0.2


def test_rater_runs_the_model_on_the_extracted_patches() -> None:
    """With a fixture model whose level is the patch's mean brightness, the rater's output is
    exactly that of the patches (so extraction and preprocessing feed the model as stated)."""
    rater = CompletionRater(FIXTURES / "mean_level.onnx", threads=1)
    fr = next(labelled_frames(HELD_OUT_SEED + 2, 1))
    pts = sample_points_px(fr.calib)
    expected = to_input(extract_patches(fr.image, pts)).mean(axis=(1, 2, 3))
    assert np.allclose(rater.rate(fr.image, pts), expected, atol=1e-5)


def test_missing_model_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(CompletionModelError, match=r"none\.onnx does not exist"):
        CompletionRater(tmp_path / "none.onnx")


def test_unreadable_model_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "garbage.onnx"
    bad.write_bytes(b"this is not a protobuf" * 10)
    with pytest.raises(CompletionModelError, match=r"garbage\.onnx: not a loadable ONNX model"):
        CompletionRater(bad)


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("wrong_version.onnx", "model version '99', this ARDS needs version 1"),
        ("wrong_shape.onnx", "input shape ['n', 3, 24, 24], expected [N, 3, 32, 32]"),
        ("no_metadata.onnx", "not an ARDS completion model"),
    ],
)
def test_mismatched_model_names_file_and_reason(name: str, message: str) -> None:
    with pytest.raises(CompletionModelError) as exc:
        CompletionRater(FIXTURES / name)
    text = str(exc.value)
    assert name in text and message in text
    assert "\n" not in text
