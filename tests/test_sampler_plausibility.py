"""The sampler's stuck check: a run of identical ADC codes is flagged once the noise floor
measured at tare makes it implausible, within 100 ms for the load cell's noise, and never for
a noisy reading that merely repeats a code now and then."""

from __future__ import annotations

import numpy as np
from ards import channels
from ards.sampler import SamplerConfig
from ards.sampler.plausibility import StuckDetector, measure_noise_floor
from test_sampler_core import Rig

Force = channels.message_class("force_sample_t")


def test_the_run_that_flags_follows_the_noise_floor() -> None:
    rng = np.random.default_rng(3)
    noisy = measure_noise_floor([round(float(v)) for v in rng.normal(0, 8.0, 64)])
    assert noisy is not None and 6 <= noisy.codes_rms <= 10
    assert 6 <= noisy.run_codes <= 13  # about 70 ms at 128 SPS: within the 100 ms bound
    assert noisy.detect_s(128.0) <= 0.1
    quiet = measure_noise_floor([round(float(v)) for v in rng.normal(0, 1.0, 64)])
    assert quiet is not None and quiet.run_codes > noisy.run_codes
    flat = measure_noise_floor([5] * 64)  # a noise-free input: the check cannot work
    assert flat is not None and flat.run_codes == 0
    assert measure_noise_floor([1, 2, 3]) is None  # too short to measure


def test_noise_never_flags_and_a_frozen_code_does() -> None:
    rng = np.random.default_rng(4)
    det = StuckDetector()
    det.calibrate([round(float(v)) for v in rng.normal(100, 8.0, 64)])
    assert not any(det.observe(round(float(v))) for v in rng.normal(100, 8.0, 128 * 60))
    flags = [det.observe(123) for _ in range(20)]
    assert flags.index(True) == det.floor.run_codes - 1
    assert not det.observe(124)


def test_a_frozen_conversion_register_is_flagged_stuck_within_100_ms() -> None:
    rig = Rig(
        SamplerConfig(source="sim", stuck_seconds=0.0),
        noise_v_rms=0.001,
        faults=[("stuck", 1.5, 1.0)],
    )
    rig.sampler.start()
    t0 = rig.clock.t
    rig.run(1.4)
    assert not any(m.status & Force.STATUS_STUCK for m in rig.force)  # noise: never flagged
    status = rig.status[-1]
    assert status.stuck_run_codes > 0 and status.noise_codes_rms > 3
    assert status.source_id == rig.sampler.source_id != 0
    assert {m.source_id for m in rig.force} == {rig.sampler.source_id}
    rig.run(0.6)
    flagged = [m for m in rig.force if m.status & Force.STATUS_STUCK]
    assert flagged
    first = flagged[0].utime_sample * 1e-6 - t0
    assert 1.5 < first <= 1.5 + 0.1
    assert any("reading stuck" in s.message for s in rig.status)
    rig.run(1.0)  # the fault ends: the codes change again
    assert not rig.force[-1].status & Force.STATUS_STUCK


def test_two_samplers_have_different_identities() -> None:
    a, b = Rig(), Rig()
    assert a.sampler.source_id != b.sampler.source_id
    assert a.sampler.source_id > 0 and b.sampler.source_id > 0
