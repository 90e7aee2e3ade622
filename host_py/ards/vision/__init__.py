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

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
from ards_msgs.enums import DeflectionState

from ards.config import ConfigError
from ards.vision.config import (
    DEFAULT_CONFIG_PATH,
    SGBM_MODES,
    DetectorConfig,
    StereoConfig,
    load_detector_config,
)

try:
    from ards import _host
except ImportError as exc:  # the Raspberry Pi profile builds without the C++ vision core
    raise ImportError(
        f"ards.vision needs the C++ module ards._host, which is not built here ({exc}); "
        "build with ARDS_WITH_HOST_CPP=ON (the default)"
    ) from exc

__all__ = [
    "DEFAULT_CONFIG_PATH",
    "STATE_DETACHABLE",
    "STATE_INVALID",
    "STATE_NON_DETACHABLE",
    "DeflectionDetector",
    "DeflectionResult",
    "DepthEstimator",
    "DetectorConfig",
    "StereoCalibration",
    "StereoConfig",
    "load_detector_config",
]

# deflection_t.STATE_*, generated from lcm_types/deflection_t.lcm at build time.
STATE_NON_DETACHABLE = DeflectionState.NON_DETACHABLE
STATE_DETACHABLE = DeflectionState.DETACHABLE
STATE_INVALID = DeflectionState.INVALID
STATE_NAMES = {int(s): s.name.lower() for s in DeflectionState}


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


def _sgbm_params(cfg: StereoConfig) -> Any:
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


def _refine_params(cfg: StereoConfig) -> Any:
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


def detector_params(config: DetectorConfig) -> Any:
    """The C++ parameter struct for a DetectorConfig (ConfigError if C++ refuses a value)."""
    p = _host.DetectorParams()
    p.path_from_task = config.path.mode == "task"
    p.path_centre_task = cast("tuple[float, float, float]", tuple(config.path.centre_task_mm))
    p.path_radius_mm = config.path.radius_mm
    p.path_centre_px = cast("tuple[float, float]", tuple(config.path.centre_px))
    p.path_radius_px = config.path.radius_px
    p.crop_half_size_mm = config.crop.half_size_mm
    p.sgbm = _sgbm_params(config.stereo)
    p.refine = _refine_params(config.stereo)
    p.restart_valid_ratio = config.stereo.restart_valid_ratio
    seg = config.segmentation
    p.shell = _host.HsvRange(*seg.shell_hsv)
    p.exclude = [_host.HsvRange(*r) for r in seg.exclude_hsv]
    p.erode_px = seg.erode_px
    p.inner_margin_mm = seg.inner_margin_mm
    p.outer_margin_mm = seg.outer_margin_mm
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


def _as_calibration(calib: StereoCalibration | str | Path) -> StereoCalibration:
    return calib if isinstance(calib, StereoCalibration) else StereoCalibration.load(calib)


class DepthEstimator:
    """Depth (mm, Z in the left rectified camera, NaN invalid) from a stereo pair."""

    def __init__(
        self, calib: StereoCalibration | str | Path, config: StereoConfig | None = None
    ) -> None:
        self.calib = _as_calibration(calib)
        self.config = config or StereoConfig()
        try:
            self._native = _host.DepthEstimator(
                self.calib.native, _sgbm_params(self.config), _refine_params(self.config)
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


@dataclass(frozen=True)
class DeflectionResult:
    """One frame's detector output: the fields of ``deflection_t`` plus diagnostics."""

    state: int
    inner_mean_mm: float
    outer_mean_mm: float
    d_mean_mm: float
    threshold_mm: float
    inner_px: int
    outer_px: int
    valid_fraction: float
    processing_ms: float
    reason: str = ""
    restarted: bool = False
    crop: tuple[int, int, int, int] = (0, 0, 0, 0)
    stage_ms: dict[str, float] = field(default_factory=dict)
    # With masks=True (crop-sized): residual mm (NaN invalid), inner/outer masks (uint8 0/255),
    # watershed labels (int32: 1 inner, 2 outer, -1 boundary).
    residual: np.ndarray | None = None
    inner_mask: np.ndarray | None = None
    outer_mask: np.ndarray | None = None
    labels: np.ndarray | None = None

    @property
    def state_name(self) -> str:
        return STATE_NAMES[self.state]

    @property
    def detachable(self) -> bool:
        return self.state == STATE_DETACHABLE

    def to_dict(self) -> dict[str, Any]:
        """Everything but the arrays, for --json and logs."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) or v is None:
                continue
            out[f.name] = list(v) if isinstance(v, tuple) else v
        out["state_name"] = self.state_name
        return out


class DeflectionDetector:
    """The Deflection Detector for one calibration and one configuration."""

    def __init__(
        self, calib: StereoCalibration | str | Path, config: DetectorConfig | None = None
    ) -> None:
        self.calib = _as_calibration(calib)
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
