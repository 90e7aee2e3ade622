"""The online stiffness estimator (ards.workflow.stiffness) on synthetic presses: a known
stiffness with noise converges, its uncertainty is honest, a drop is followed thanks to the
forgetting, and the classifier decides free / attached with the stated confidence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ards.config import ConfigError
from ards.workflow import load_config
from ards.workflow.config import StiffnessConfig
from ards.workflow.palpation import thresholds
from ards.workflow.stiffness import UNDETERMINED, Estimate, LineFit, PressEstimator, classify

NOISE_N = 0.002  # the simulated load cell's 2 mN rms
STEP_MM = 0.05 / 128  # the tip's travel per FORCE sample at v_z = 0.05 mm/s


def press(k: float, n: int, rng: np.random.Generator, f0: float = 0.015):
    x = STEP_MM * np.arange(n)
    return x, f0 + k * x + rng.normal(0.0, NOISE_N, n)


@pytest.mark.parametrize("k", [0.8, 2.0, 30.0, 60.0])
def test_known_stiffness_with_noise_converges_within_its_uncertainty(k: float) -> None:
    rng = np.random.default_rng(1)
    fit = LineFit(forgetting=1.0, noise_floor=0.0)
    x, f = press(k, 200, rng)
    for xi, fi in zip(x, f):
        fit.update(xi, fi)
    e = fit.estimate()
    assert abs(e.slope - k) < 4 * e.sd
    # Ordinary least squares: sd = noise / sqrt(sum (x - mean)^2).
    expected_sd = NOISE_N / math.sqrt(float(((x - x.mean()) ** 2).sum()))
    assert e.sd == pytest.approx(expected_sd, rel=0.2)
    assert e.noise_sd == pytest.approx(NOISE_N, rel=0.2)


def test_uncertainty_is_calibrated_over_many_presses() -> None:
    """The slope's error lies within 2 sd in ~95 % of presses (the Gaussian the decision uses)."""
    rng = np.random.default_rng(7)
    inside = 0
    for _ in range(300):
        fit = LineFit(forgetting=0.97, noise_floor=0.0)
        x, f = press(30.0, 40, rng)
        for xi, fi in zip(x, f):
            fit.update(xi, fi)
        e = fit.estimate()
        inside += abs(e.slope - 30.0) < 2 * e.sd
    assert 0.90 <= inside / 300 <= 0.99


def test_a_drop_in_stiffness_is_followed_within_stated_samples_thanks_to_forgetting() -> None:
    """A bridge cracks: 30 N/mm -> 1 N/mm along the same line (no fall of the force). With the
    default forgetting 0.95 (memory ~20 samples) the estimate is half-way (15 N/mm) within 40
    samples and confidently free (P(k < 4 N/mm) >= 0.99) within 110 (0.86 s at 128 /s);
    without forgetting it is still far above."""
    rng = np.random.default_rng(3)
    forgetting = StiffnessConfig().forgetting
    fits = {lam: LineFit(forgetting=lam, noise_floor=NOISE_N) for lam in (forgetting, 1.0)}
    x = STEP_MM * np.arange(400)
    k = np.where(np.arange(400) < 200, 30.0, 1.0)
    f = np.concatenate([[0.0], np.cumsum(k[1:] * STEP_MM)]) + rng.normal(0.0, NOISE_N, 400)
    halfway = free = None
    for i, (xi, fi) in enumerate(zip(x, f)):
        for fit in fits.values():
            fit.update(xi, fi)
        e = fits[forgetting].estimate()
        if i >= 200 and halfway is None and e.slope < 15.0:
            halfway = i - 200
        if i >= 200 and free is None and 1.0 - e.p_above(4.0) >= 0.99:
            free = i - 200
    assert halfway is not None and halfway <= 40
    assert free is not None and free <= 110
    assert fits[1.0].estimate().slope > 10.0  # ordinary least squares still remembers 30


def test_no_travel_gives_no_slope() -> None:
    fit = LineFit(forgetting=0.97)
    for _ in range(20):
        fit.update(0.1, 0.2)
    assert fit.estimate() == UNDETERMINED or math.isinf(fit.estimate().sd)
    assert fit.estimate().p_above(1.0) == 0.5


def test_min_samples_before_the_slope_counts() -> None:
    fit = LineFit(forgetting=1.0, noise_floor=NOISE_N, min_samples=5)
    for i in range(4):
        fit.update(i * STEP_MM, 30 * i * STEP_MM)
    assert math.isinf(fit.estimate().sd)
    fit.update(4 * STEP_MM, 30 * 4 * STEP_MM)
    e = fit.estimate()
    assert math.isfinite(e.sd) and e.slope == pytest.approx(30.0)
    assert e.sd >= NOISE_N / math.sqrt(10 * STEP_MM**2) * 0.99  # the floor, not zero


def est(slope: float, sd: float) -> Estimate:
    return Estimate(slope, sd, 0.0, NOISE_N, 10, 10.0)


CLS = dict(attached_k_n_mm=8.0, free_k_n_mm=4.0, free_compliance_mm_n=0.2, confidence=0.99)


def test_classifier_states_and_confidence() -> None:
    d = classify(est(30.0, 2.0), UNDETERMINED, **CLS)
    assert (d.state, d.by) == ("attached", "tip") and d.confidence > 0.999
    d = classify(est(1.0, 0.25), UNDETERMINED, **CLS)
    assert (d.state, d.by) == ("free", "tip")
    # P(0 < k < 4) under N(1, 0.25^2)
    phi = lambda z: 0.5 * math.erfc(-z / math.sqrt(2))  # noqa: E731
    assert d.confidence == pytest.approx(phi(3.0 / 0.25) - phi(-1.0 / 0.25))
    assert classify(est(1.0, 0.5), UNDETERMINED, **CLS).state == "undecided"  # P(k < 0) 2 %
    # A force falling as the tip advances (a bridge giving way) is no stiffness: undecided.
    assert classify(est(-3.5, 0.3), UNDETERMINED, **CLS).state == "undecided"
    # Between the thresholds, or too uncertain: undecided.
    assert classify(est(6.0, 0.1), UNDETERMINED, **CLS).state == "undecided"
    assert classify(est(12.0, 3.0), UNDETERMINED, **CLS).state == "undecided"
    # The flap's deflection following the force says free whatever the tip feels (either sign).
    d = classify(est(12.0, 0.5), est(-0.6, 0.05), **CLS)
    assert (d.state, d.by) == ("free", "flap")
    # A flap that does not move does not object to attached, nor does one not yet determined
    # (the first frames: the force has hardly moved, |c| is all uncertainty).
    assert classify(est(30.0, 2.0), est(0.001, 0.01), **CLS).state == "attached"
    assert classify(est(30.0, 2.0), est(-0.03, 5.0), **CLS).state == "attached"
    # A flap whose deflection follows the force, but not yet confidently, holds it back.
    assert classify(est(30.0, 2.0), est(0.3, 0.1), **CLS).state == "undecided"


BENDING = dict(CLS, free_compliance_mm_n=0.15, attached_compliance_mm_n=0.05)


def test_where_the_bone_bends_the_flap_against_its_rim_decides() -> None:
    """A skull: an attached flap in soft bone feels as soft at the tip as a free one."""
    soft_tip = est(1.8, 0.2)  # confidently below free_k_n_mm
    # Egg rules: the soft tip alone says free.
    assert classify(soft_tip, UNDETERMINED, **CLS).state == "free"
    # Bending bone: the tip's free waits for the flap to move against its rim ...
    assert classify(soft_tip, UNDETERMINED, **BENDING).state == "undecided"
    assert classify(soft_tip, est(0.08, 0.05), **BENDING).state == "undecided"
    d = classify(soft_tip, est(0.12, 0.01), **BENDING)
    assert (d.state, d.by) == ("free", "tip")
    # ... and a flap that stays with its rim is attached, however soft the tip.
    d = classify(soft_tip, est(0.01, 0.01), **BENDING)
    assert (d.state, d.by) == ("attached", "flap")
    assert d.confidence == pytest.approx(est(0.01, 0.01).p_within(0.05))
    # The flap clearly moving against its rim is free, as on an egg.
    assert classify(est(30.0, 2.0), est(0.3, 0.02), **BENDING).state == "free"
    # The tip's stiff attached still holds where the flap does not object.
    assert classify(est(30.0, 2.0), est(0.02, 0.05), **BENDING).state == "attached"


def test_attached_compliance_must_stay_below_free_compliance(tmp_path) -> None:
    f = tmp_path / "w.toml"
    f.write_text(
        "[palpation.stiffness]\nfree_compliance_mm_n = 0.1\nattached_compliance_mm_n = 0.2\n"
    )
    with pytest.raises(ConfigError, match=r"attached_compliance_mm_n = 0\.2"):
        load_config(f)


def test_press_estimator_on_synthetic_attached_and_free_presses() -> None:
    th = thresholds(StiffnessConfig())
    rng = np.random.default_rng(5)
    for k, want, within in ((30.0, "attached", 8), (0.8, "free", 40)):
        pe = PressEstimator(th, NOISE_N)
        x, f = press(k, 200, rng)
        decided = None
        for i, (xi, fi) in enumerate(zip(x, f)):
            pe.add_force(i / 128, xi, fi)
            if pe.decision().state != "undecided":
                decided = i
                break
        assert decided is not None and decided < within, (k, decided)
        assert pe.decision().state == want


@pytest.mark.parametrize("seed", range(12))
def test_a_stiff_flap_is_decided_attached_with_the_first_frames_still_undetermined(
    seed: int,
) -> None:
    """60 N/mm at the tip (3 N/s at 0.05 mm/s): decided within 6 samples of the fit's start,
    although the 20 Hz frames seen by then were captured on the 2 s descent before contact,
    at ~0 N (their compliance is all uncertainty and must not hold the decision back)."""
    th = thresholds(StiffnessConfig())
    rng = np.random.default_rng(seed)
    pe = PressEstimator(th, NOISE_N)
    for j in range(40):  # the descent's frames: the flap at rest, the force noise about 0
        pe.add_frame(j / 20, rng.normal(0.0, NOISE_N), rng.normal(0.0, 0.002))
    x, f = press(60.0, 40, rng)
    decided = None
    for i, (xi, fi) in enumerate(zip(x, f)):
        pe.add_force(2.0 + i / 128, xi, fi)
        if pe.decision().state != "undecided":
            decided = i
            break
    assert decided is not None and decided <= 6
    assert pe.decision().state == "attached"


def test_flap_fit_pairs_frames_and_decides_free() -> None:
    th = thresholds(StiffnessConfig())
    pe = PressEstimator(th, NOISE_N)
    rng = np.random.default_rng(2)
    for i in range(12):  # 20 Hz frames of a flap on a 1.8 N/mm membrane
        f = 0.01 * i
        pe.add_frame(i / 20, f, -f / 1.8 + rng.normal(0.0, 0.002))
    pe.add_frame(1.0, math.nan, 0.1)  # a frame older than the force history is skipped
    assert len(pe.frames) == 12
    d = pe.decision()
    assert (d.state, d.by) == ("free", "flap")


def test_config_strategy_and_points() -> None:
    cfg = load_config(None)
    assert cfg.palpation.strategy == "deflection" and cfg.palpation.points == "lowest_completion"


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        (
            "[palpation]\nstrategy = 'lowest_completion'\n",
            "palpation.strategy = 'lowest_completion': the press points are palpation.points",
        ),
        ("[palpation]\nstrategy = 'random'\n", "palpation.strategy = 'random': must be one of"),
        ("[palpation]\npoints = 'random'\n", "palpation.points = 'random': must be one of"),
        (
            "[palpation.stiffness]\nfree_k_n_mm = 20.0\n",
            "palpation.stiffness.free_k_n_mm = 20.0: above attached_k_n_mm",
        ),
        ("[palpation.stiffness]\nconfidence = 0.2\n", "palpation.stiffness.confidence = 0.2"),
    ],
)
def test_config_errors_name_the_field(tmp_path, toml: str, message: str) -> None:
    p = tmp_path / "w.toml"
    p.write_text(toml)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(".", r"\.")):
        load_config(p)


# --- the press on the fake rig (tests/workflow_fakes): the rule in the supervisor ---------------


def fake_round(strategy: str, initial_fraction: float, **egg):
    from ards.workflow import Phase
    from workflow_fakes import FakeEgg, FakeRig, fast_config

    cfg = fast_config(palpation={"strategy": strategy})
    rig = FakeRig(cfg=cfg, egg=FakeEgg(initial_fraction=initial_fraction, **egg))
    rig.sup.start()
    rig.run(300, until=lambda: rig.sup.phase is Phase.REPEAT_DRILLING or rig.sup.finished)
    return rig, rig.sup.presses


@pytest.mark.parametrize("strategy", ["deflection", "stiffness"])
def test_attached_press_stops_early_only_with_the_stiffness_rule(strategy: str) -> None:
    # attached: 60 N/mm contact in series with a 300 N/mm flap (50 N/mm at the tip)
    rig, presses = fake_round(strategy, 0.9, k_contact=60.0, k_attached=300.0)
    assert len(presses) == 4 and all(p.result == 2 for p in presses)  # non-detachable
    peaks = [p.record.peak_force_n for p in presses]
    if strategy == "stiffness":
        assert all(p.rule == "stiffness" for p in presses)
        assert all(p.record.state == "attached" and p.record.confidence >= 0.99 for p in presses)
        assert all(k.record.k_tip_n_mm == pytest.approx(50.0, rel=0.2) for k in presses)
        assert max(peaks) <= 0.20
    else:
        assert all(p.rule == "force_limit" for p in presses)
        assert min(peaks) >= 0.30  # the limit less its 30 ms lead at 2.5 N/s
        # the estimator still records its fit (the report's plot), deciding nothing
        assert all(p.record.k_tip_n_mm == pytest.approx(50.0, rel=0.2) for p in presses)


def test_free_press_is_decided_before_the_deflection_rule_would_fire() -> None:
    # a cut-through flap on a 1 N/mm membrane behind a 60 N/mm shell contact
    rig, presses = fake_round("stiffness", 1.0, k_contact=60.0)
    assert rig.sup.phase.name == "DONE"
    assert len(presses) == 4 and all(p.result == 1 for p in presses)  # detachable
    assert all(p.rule == "stiffness" and p.record.state == "free" for p in presses)
    # the fake's |dD| is 0.8 x the flap's deflection: under the 0.12 mm threshold at the stop
    assert all(abs(p.d_mean_mm) < 0.12 for p in presses)
