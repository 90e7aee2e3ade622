"""Stereo calibration and depth: the Python face of the C++ ``StereoCalibration``,
``Rectification`` and ``DepthEstimator`` (numpy in, numpy out)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ards.config import ConfigError
from ards.vision._native import _host
from ards.vision.config import SGBM_MODES, StereoConfig


class StereoCalibration:
    """A stereo calibration: OpenCV FileStorage YAML with K1, D1, K2, D2, R, T, size, T_task_cam."""

    def __init__(self, native: Any) -> None:
        self._native = native
        self._rect: Any = None

    @classmethod
    def load(cls, path: str | Path) -> StereoCalibration:
        p = Path(path)
        if not p.exists():
            raise FileNotFoundError(f"calibration file {p} does not exist")
        return cls(_host.StereoCalibration.load(str(p)))

    @property
    def native(self) -> Any:
        return self._native

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        w, h = self._native.image_size
        return int(w), int(h)

    @property
    def baseline_mm(self) -> float:
        return float(self._native.baseline_mm)

    @property
    def T_task_cam(self) -> np.ndarray:
        return np.asarray(self._native.T_task_cam)

    @property
    def rectification(self) -> Any:
        """R1, R2, P1, P2, Q, focal_px, baseline_mm, disparity_offset, project_task, rectify_*."""
        if self._rect is None:
            self._rect = _host.Rectification(self._native)
        return self._rect


def sgbm_params(cfg: StereoConfig) -> Any:
    s = cfg.sgbm
    p = _host.SgbmParams()
    p.mode = SGBM_MODES[s.mode]
    p.block_size = s.block_size
    p.num_disparities = s.num_disparities
    p.auto_min_disparity = s.auto_range
    p.min_disparity = s.min_disparity
    p.p1, p.p2 = s.p1, s.p2
    p.disp12_max_diff = s.disp12_max_diff
    p.pre_filter_cap = s.pre_filter_cap
    p.uniqueness_ratio = s.uniqueness_ratio
    p.speckle_window_size = s.speckle_window_size
    p.speckle_range = s.speckle_range
    return p


def refine_params(cfg: StereoConfig) -> Any:
    r = cfg.refine
    p = _host.RefineParams()
    for name in (
        "enabled",
        "window_radius",
        "iterations",
        "pyramid_levels",
        "lanczos",
        "prefilter_sigma",
        "max_error_ratio",
        "min_variance",
        "max_change_px",
    ):
        setattr(p, name, getattr(r, name))
    return p


def as_calibration(calib: StereoCalibration | str | Path) -> StereoCalibration:
    return calib if isinstance(calib, StereoCalibration) else StereoCalibration.load(calib)


class DepthEstimator:
    """Depth (mm, Z in the left rectified camera, NaN invalid) from a stereo pair."""

    def __init__(
        self, calib: StereoCalibration | str | Path, config: StereoConfig | None = None
    ) -> None:
        self.calib = as_calibration(calib)
        self.config = config or StereoConfig()
        try:
            self._native = _host.DepthEstimator(
                self.calib.native, sgbm_params(self.config), refine_params(self.config)
            )
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    def depth(
        self,
        left: np.ndarray,
        right: np.ndarray,
        roi: tuple[int, int, int, int] | None = None,
    ) -> np.ndarray:
        """float32 depth over the rectified left image, or over ``roi`` = (x, y, w, h)."""
        return self._native.depth(left, right, roi)

    def disparity(
        self,
        left: np.ndarray,
        right: np.ndarray,
        roi: tuple[int, int, int, int] | None = None,
    ) -> np.ndarray:
        return self._native.disparity(left, right, roi)

    @property
    def rectification(self) -> Any:
        return self._native.rectification
