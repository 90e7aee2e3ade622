"""ards.vision's pure modules (configuration, results) import without the compiled core, as on
the Raspberry Pi profile; the computing classes then fail with the line that says how to build
them. The package's names stay importable from ``ards.vision``."""

from __future__ import annotations

import subprocess
import sys

import ards.vision as vision
from ards.vision import detector, result, stereo

WITHOUT_CORE = "import sys; sys.modules['ards._host'] = None  # as if never built\n"


def run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", WITHOUT_CORE + code], capture_output=True, text=True, timeout=120
    )


def test_config_and_result_import_without_the_compiled_core() -> None:
    out = run(
        "from ards.vision.config import load_detector_config, DEFAULT_CONFIG_PATH\n"
        "from ards.vision import STATE_DETACHABLE, DeflectionResult\n"
        "print(load_detector_config(DEFAULT_CONFIG_PATH).classifier.threshold_mm,"
        " STATE_DETACHABLE)\n"
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["0.12", "1"]


def test_the_detector_without_the_core_says_how_to_build_it() -> None:
    out = run("from ards.vision import DeflectionDetector\n")
    assert out.returncode != 0
    assert "ARDS_WITH_HOST_CPP=ON" in out.stderr.strip().splitlines()[-1]


def test_the_package_names_are_the_modules_objects() -> None:
    assert vision.DeflectionDetector is detector.DeflectionDetector
    assert vision.StereoCalibration is stereo.StereoCalibration
    assert vision.DepthEstimator is stereo.DepthEstimator
    assert vision.DeflectionResult is result.DeflectionResult
    assert sorted(vision.__all__) == sorted(set(vision.__all__))
    for name in vision.__all__:
        assert getattr(vision, name) is not None
