"""A reduced fault matrix in every `make test` (the whole one is bench/faults.py): the faults of
issue 14's hazard, each at an onset drawn inside its phase of a fault-free reference run, in the
lockstep runtime, judged by the simulator's truth."""

from __future__ import annotations

import pytest
from ards.runtime import fault_matrix as fm
from ards.workflow import WorkflowConfig

pytestmark = pytest.mark.slow
SAMPLE_PERIOD_S = 1 / 128
CFG = WorkflowConfig()


@pytest.fixture(scope="module")
def windows() -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {}
    for scenario in ("detachable", "near-complete-attached"):
        out.update(fm.reference_windows(scenario, 1).phases)
    return out


def _in_contact(window: tuple[float, float]) -> float:
    """A moment in the last tenth of a press: the tip is on the flap, the force rising."""
    a, b = window
    return b - 0.1 * (b - a)


def test_reference_runs_have_every_phase(windows: dict) -> None:
    assert set(windows) == set(fm.PHASES)
    assert len(windows["touch_off"]) == CFG.touch_off.ring_points * 2
    assert len(windows["press_attached"]) == CFG.palpation.num_points
    assert all(b > a for w in windows.values() for a, b in w)
    onsets = fm.draw_onsets(windows["press_attached"], 3, seed=5)
    assert onsets == sorted(onsets)  # stratified: one in each third of the presses' time
    assert onsets == fm.draw_onsets(windows["press_attached"], 3, seed=5)


def test_a_sensor_stuck_mid_press_on_an_attached_flap_stops_the_press(windows: dict) -> None:
    """The issue's hazard: stuck at ~0.2 N in a press, the press went on to 3.5 N."""
    onset = _in_contact(windows["press_attached"][0])
    r = fm.run_one("stuck_sensor", "press_attached", onset)
    assert r.tripped and "stuck" in r.trip_reason
    assert r.safe(CFG), r
    assert r.true_peak_n <= CFG.palpation.force_limit_n + 0.05
    assert r.onset_delay_s is not None and r.onset_delay_s <= 0.1  # within 100 ms of the freeze
    assert r.delay_s is not None and r.delay_s <= 3 * SAMPLE_PERIOD_S


def test_an_amplifier_rail_below_full_scale_stops_the_press(windows: dict) -> None:
    onset = windows["press_attached"][1][0]  # from the press's start: clipped once past 0.25 N
    r = fm.run_one("force_rail", "press_attached", onset)
    # With the shunt resistor in (its 0.5 N step is above the rail), the rail clips the step
    # in the air and the gain check stops the press before contact; without it, flat codes.
    assert r.tripped and ("stuck" in r.trip_reason or "gain check failed" in r.trip_reason)
    assert r.safe(CFG), r
    assert r.delay_s is not None and r.delay_s <= 3 * SAMPLE_PERIOD_S


def test_a_second_sampler_on_the_channel_trips_during_a_touch_off(windows: dict) -> None:
    onset = _in_contact(windows["touch_off"][2])
    r = fm.run_one("second_sampler", "touch_off", onset)
    assert r.tripped and "second FORCE source" in r.trip_reason
    assert r.safe(CFG), r
    assert r.delay_s is not None and r.delay_s <= 3 * SAMPLE_PERIOD_S


def test_a_dropout_while_drilling_stops_within_the_watchdog(windows: dict) -> None:
    a, b = windows["drilling"][0]
    r = fm.run_one("sensor_dropout", "drilling", (a + b) / 2)
    assert r.tripped and "no FORCE" in r.trip_reason
    assert r.safe(CFG), r
    assert r.delay_s is not None and r.delay_s <= 3 * SAMPLE_PERIOD_S


def test_a_drifting_zero_before_contact_stops_the_press(windows: dict) -> None:
    a, _ = windows["press_attached"][2]
    r = fm.run_one("force_drift", "press_attached", a + 0.2)  # in the air, descending
    assert r.tripped and "drift" in r.trip_reason
    assert r.safe(CFG), r


def test_a_gain_error_from_the_start_stops_the_first_touch_off(windows: dict) -> None:
    """Half the gain before any touch: the shunt resistor's step reads half, before contact."""
    a, _ = windows["touch_off"][0]
    r = fm.run_one("gain_error", "touch_off", a - 1.0, horizon_s=5.0)
    assert r.tripped and "gain check failed" in r.trip_reason, r
    assert r.true_peak_n < 0.01  # stopped in the air
    assert r.delay_s is not None and r.delay_s <= 3 * SAMPLE_PERIOD_S


def test_a_gain_error_during_a_press_descent_stops_it_in_the_air(windows: dict) -> None:
    a, _ = windows["press_attached"][0]
    r = fm.run_one("gain_error", "press_attached", a + 0.5, horizon_s=5.0)
    assert r.tripped and "gain check failed" in r.trip_reason, r
    assert r.safe(CFG), r
    assert r.delay_s is not None and r.delay_s <= 3 * SAMPLE_PERIOD_S


def test_a_gain_error_in_contact_is_told_from_a_crack_and_stops_the_press(windows: dict) -> None:
    """The unsafe run of the first matrix: half the gain with the tip on an attached flap,
    late in the press (about 0.3 N): the reading falls, the press stops and switches the
    resistor out, and the reading moves by half its step. (Early in contact the reading falls
    below the air zero at once: the below-zero check stops it.)"""
    onset = windows["press_attached"][1][1] - 0.04
    r = fm.run_one("gain_error", "press_attached", onset, horizon_s=5.0)
    assert r.tripped and "switched out in contact" in r.trip_reason, r
    assert r.safe(CFG), r
    assert r.delay_s is not None and r.delay_s <= 3 * SAMPLE_PERIOD_S


def test_the_matrix_record_keeps_every_finished_run(tmp_path) -> None:
    """bench/faults.py --runs-out appends each run as it finishes and skips those recorded."""
    path = tmp_path / "runs.jsonl"
    assert fm.load_results(path) == []
    runs = [
        fm.RunResult(
            "stuck_sensor",
            "press_attached",
            "near-complete-attached",
            1,
            120.5,
            120.6,
            120.68,
            True,
            "stuck",
            "aborted",
            0.21,
            False,
            False,
            False,
            ["k 50"],
        ),
        fm.RunResult(
            "arm_fault",
            "drilling",
            "fresh",
            1,
            140.0,
            None,
            None,
            False,
            "",
            None,
            0.9,
            False,
            False,
            True,
        ),
    ]
    for r in runs:
        fm.append_result(path, r)
    back = fm.load_results(path)
    assert back == runs
    assert back[0].delay_s == pytest.approx(0.08) and back[1].delay_s is None
