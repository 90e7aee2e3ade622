"""The Deflection Detector (paper, section 3.1) over the C++ core: configuration to C++
parameters, baseline, one result per frame."""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np

from ards.config import ConfigError
from ards.vision._native import _host
from ards.vision.config import DetectorConfig
from ards.vision.result import DeflectionResult
from ards.vision.stereo import StereoCalibration, as_calibration, refine_params, sgbm_params


def detector_params(config: DetectorConfig) -> Any:
    """The C++ parameter struct for a DetectorConfig (ConfigError if C++ refuses a value)."""
    p = _host.DetectorParams()
    p.path_from_task = config.path.mode == "task"
    p.path_centre_task = cast("tuple[float, float, float]", tuple(config.path.centre_task_mm))
    p.path_radius_mm = config.path.radius_mm
    p.path_centre_px = cast("tuple[float, float]", tuple(config.path.centre_px))
    p.path_radius_px = config.path.radius_px
    p.crop_half_size_mm = config.crop.half_size_mm
    p.sgbm = sgbm_params(config.stereo)
    p.refine = refine_params(config.stereo)
    p.restart_valid_ratio = config.stereo.restart_valid_ratio
    seg = config.segmentation
    p.shell = _host.HsvRange(*seg.shell_hsv)
    p.exclude = [_host.HsvRange(*r) for r in seg.exclude_hsv]
    p.erode_px = seg.erode_px
    p.inner_margin_mm = seg.inner_margin_mm
    p.outer_margin_mm = seg.outer_margin_mm
    p.outer_width_mm = seg.outer_width_mm
    p.check_right_view = seg.check_right_view
    c = config.classifier
    p.threshold_mm = c.threshold_mm
    p.min_inner_px = c.min_inner_px
    p.min_outer_px = c.min_outer_px
    p.outlier_mm = c.outlier_mm
    try:
        p.validate()
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    return p


class DeflectionDetector:
    """The Deflection Detector for one calibration and one configuration."""

    def __init__(
        self, calib: StereoCalibration | str | Path, config: DetectorConfig | None = None
    ) -> None:
        self.calib = as_calibration(calib)
        self.config = config or DetectorConfig()
        params = detector_params(self.config)
        try:
            self._native = _host.DeflectionDetector(self.calib.native, params)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    def set_baseline(self, left: np.ndarray, right: np.ndarray) -> None:
        """Capture the initial pair (before drilling): its depth is what residuals refer to."""
        self._native.set_baseline(left, right)

    @property
    def has_baseline(self) -> bool:
        return bool(self._native.has_baseline)

    def process(self, left: np.ndarray, right: np.ndarray, masks: bool = False) -> DeflectionResult:
        r = self._native.process(left, right, masks)
        extra: dict[str, Any] = {}
        if masks:
            extra = {
                "residual": r.residual,
                "inner_mask": r.inner_mask,
                "outer_mask": r.outer_mask,
                "labels": r.labels,
            }
        return DeflectionResult(
            state=int(r.state),
            inner_mean_mm=float(r.inner_mean_mm),
            outer_mean_mm=float(r.outer_mean_mm),
            d_mean_mm=float(r.d_mean_mm),
            threshold_mm=float(r.threshold_mm),
            inner_px=int(r.inner_px),
            outer_px=int(r.outer_px),
            valid_fraction=float(r.valid_fraction),
            processing_ms=float(r.processing_ms),
            reason=str(r.reason),
            restarted=bool(r.restarted),
            crop=cast("tuple[int, int, int, int]", tuple(r.crop)),
            stage_ms=dict(r.stage_ms),
            **extra,
        )

    @property
    def crop(self) -> tuple[int, int, int, int]:
        """(x, y, w, h) of the crop in the left rectified image."""
        return cast("tuple[int, int, int, int]", tuple(self._native.crop))

    @property
    def path_centre_px(self) -> tuple[float, float]:
        return cast("tuple[float, float]", tuple(self._native.path_centre_px))

    @property
    def path_radius_px(self) -> float:
        return float(self._native.path_radius_px)

    @property
    def baseline_depth(self) -> np.ndarray:
        return self._native.baseline_depth

    @property
    def rectification(self) -> Any:
        return self._native.rectification

    def shell_mask(self, image: np.ndarray) -> np.ndarray:
        """The HSV shell mask (uint8 0/255) of a BGR image by this configuration."""
        return self._native.shell_mask(image)
