"""The vision core's Python API: stereo calibration, depth, and the Deflection Detector.

A thin layer over the C++ module ``ards._host`` (numpy in, numpy out, no copies where the
layout allows, the GIL released while C++ works). Images are H x W x 3 uint8 BGR arrays.

    calib = StereoCalibration.load("mscs.yaml")
    detector = DeflectionDetector(calib, load_detector_config("detector.toml"))
    detector.set_baseline(left0, right0)        # the initial pair, before drilling
    result = detector.process(left, right)      # fields of deflection_t, masks on request

Method (paper, section 3.1; DESIGN.md section 6): crop around the drilling path; residual =
current depth - initial depth, where the initial pair gets SGBM plus sub-pixel refinement and the
current pair is registered directly from the initial disparity (no second pixel-locked SGBM map);
HSV thresholds, markers and watershed label the flap (inner) and the shell outside the path
(outer); dD = mean inner - mean outer; |dD| > threshold is detachable.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ards.vision.config import (
    DEFAULT_CONFIG_PATH,
    DetectorConfig,
    StereoConfig,
    load_detector_config,
)
from ards.vision.result import (
    STATE_DETACHABLE,
    STATE_INVALID,
    STATE_NAMES,
    STATE_NON_DETACHABLE,
    DeflectionResult,
)

if TYPE_CHECKING:
    from ards.vision.detector import DeflectionDetector, detector_params
    from ards.vision.stereo import DepthEstimator, StereoCalibration

__all__ = [
    "DEFAULT_CONFIG_PATH",
    "STATE_DETACHABLE",
    "STATE_INVALID",
    "STATE_NAMES",
    "STATE_NON_DETACHABLE",
    "DeflectionDetector",
    "DeflectionResult",
    "DepthEstimator",
    "DetectorConfig",
    "StereoCalibration",
    "StereoConfig",
    "detector_params",
    "load_detector_config",
]

# The classes over the compiled core load on first use, so that the pure modules (config,
# result) import on the Raspberry Pi, which builds without ards._host.
_NATIVE = {
    "DeflectionDetector": "ards.vision.detector",
    "detector_params": "ards.vision.detector",
    "DepthEstimator": "ards.vision.stereo",
    "StereoCalibration": "ards.vision.stereo",
}


def __getattr__(name: str) -> Any:
    if name in _NATIVE:
        import importlib

        value = getattr(importlib.import_module(_NATIVE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ards.vision' has no attribute {name!r}")
