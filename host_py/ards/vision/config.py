"""Deflection Detector settings: dataclasses with the defaults, loaded from TOML by ards.config.

The shipped ``detector.toml`` (next to this file) documents every setting with its default; a
test keeps the two in step. ``load_detector_config(path)`` reads a file over these defaults and
refuses unknown keys, wrong types and out-of-range values, naming the field and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ards import drill_path
from ards.config import ConfigError, load_toml

DEFAULT_CONFIG_PATH = Path(__file__).with_name("detector.toml")

SGBM_MODES = {"sgbm": 0, "hh": 1, "3way": 2, "hh4": 3}


@dataclass
class PathConfig:
    """Where the drilling circle lies: projected from the task frame, or given in the image."""

    mode: str = field(default="task", metadata={"choices": ("task", "image")})
    centre_task_mm: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    radius_mm: float = field(default=drill_path.RADIUS_MM, metadata={"min": 0.1})
    centre_px: list[float] = field(default_factory=lambda: [480.0, 270.0])
    radius_px: float = field(default=130.0, metadata={"min": 1.0})

    def validate(self) -> None:
        if len(self.centre_task_mm) != 3:
            raise ConfigError(f"path.centre_task_mm = {self.centre_task_mm!r}: expected [x, y, z]")
        if len(self.centre_px) != 2:
            raise ConfigError(f"path.centre_px = {self.centre_px!r}: expected [x, y]")


@dataclass
class CropConfig:
    """Preprocessing: a fixed square around the path centre (left rectified image)."""

    half_size_mm: float = field(default=5.5, metadata={"min": 0.5})


@dataclass
class SgbmConfig:
    mode: str = field(default="3way", metadata={"choices": tuple(SGBM_MODES)})
    block_size: int = field(default=5, metadata={"min": 1, "max": 21})
    num_disparities: int = field(default=64, metadata={"min": 16})
    auto_range: bool = True  # centre the search on the path's expected disparity
    min_disparity: int = 0  # used when auto_range is false
    p1: int = field(default=0, metadata={"min": 0})  # 0: 8 * block_size^2
    p2: int = field(default=0, metadata={"min": 0})  # 0: 32 * block_size^2
    disp12_max_diff: int = 1
    pre_filter_cap: int = field(default=31, metadata={"min": 1, "max": 63})
    uniqueness_ratio: int = field(default=10, metadata={"min": 0, "max": 100})
    speckle_window_size: int = field(default=100, metadata={"min": 0})
    speckle_range: int = field(default=2, metadata={"min": 0})

    def validate(self) -> None:
        if self.block_size % 2 == 0:
            raise ConfigError(f"stereo.sgbm.block_size = {self.block_size}: must be odd")
        if self.num_disparities % 16:
            raise ConfigError(
                f"stereo.sgbm.num_disparities = {self.num_disparities}: must be a multiple of 16"
            )
        if self.p2 and self.p2 <= self.p1:
            raise ConfigError(f"stereo.sgbm.p2 = {self.p2}: must be 0 (auto) or > p1")


@dataclass
class RefineConfig:
    enabled: bool = True
    window_radius: int = field(default=4, metadata={"min": 1, "max": 15})
    iterations: int = field(default=2, metadata={"min": 1, "max": 50})
    pyramid_levels: int = field(default=2, metadata={"min": 1, "max": 4})
    lanczos: bool = True
    max_error_ratio: float = field(default=0.5, metadata={"min": 0.0})
    min_variance: float = field(default=1.0, metadata={"min": 0.0})
    max_change_px: float = field(default=8.0, metadata={"min": 0.1})
    prefilter_sigma: float = field(default=0.0, metadata={"min": 0.0, "max": 5.0})


@dataclass
class StereoConfig:
    sgbm: SgbmConfig = field(default_factory=SgbmConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    restart_valid_ratio: float = field(default=0.7, metadata={"min": 0.0, "max": 1.0})


def _check_hsv(where: str, value: list[int]) -> None:
    if len(value) != 6:
        raise ConfigError(f"{where} = {value!r}: expected [h_lo, s_lo, v_lo, h_hi, s_hi, v_hi]")
    for i, (v, hi) in enumerate(zip(value, (180, 255, 255, 180, 255, 255))):
        if not 0 <= v <= hi:
            raise ConfigError(f"{where} = {value!r}: element {i} ({v}) outside 0..{hi}")
    if value[1] > value[4] or value[2] > value[5]:
        raise ConfigError(f"{where} = {value!r}: a low S or V bound is above its high bound")


@dataclass
class SegmentationConfig:
    # OpenCV HSV (H 0..180): [h_lo, s_lo, v_lo, h_hi, s_hi, v_hi]; h_lo > h_hi wraps around red.
    shell_hsv: list[int] = field(default_factory=lambda: [8, 60, 110, 30, 255, 255])
    exclude_hsv: list[list[int]] = field(default_factory=list)
    erode_px: int = field(default=5, metadata={"min": 0, "max": 50})
    inner_margin_mm: float = field(default=0.8, metadata={"min": 0.0})
    outer_margin_mm: float = field(default=0.8, metadata={"min": 0.0})
    # The outer area reaches radius + margin + width (0: the crop's edge): a narrow rim where
    # the bone around the window bends under a press, so dD is the flap against its rim.
    outer_width_mm: float = field(default=0.0, metadata={"min": 0.0})
    check_right_view: bool = True

    def validate(self) -> None:
        _check_hsv("segmentation.shell_hsv", self.shell_hsv)
        for i, r in enumerate(self.exclude_hsv):
            _check_hsv(f"segmentation.exclude_hsv[{i}]", r)


@dataclass
class ClassifierConfig:
    threshold_mm: float = field(default=0.12, metadata={"min": 1e-6})
    min_inner_px: int = field(default=1500, metadata={"min": 1})
    min_outer_px: int = field(default=1500, metadata={"min": 1})
    outlier_mm: float = field(default=1.0, metadata={"min": 0.0})


@dataclass
class DetectorConfig:
    path: PathConfig = field(default_factory=PathConfig)
    crop: CropConfig = field(default_factory=CropConfig)
    stereo: StereoConfig = field(default_factory=StereoConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)

    def validate(self) -> None:
        if self.crop.half_size_mm <= self.path.radius_mm + self.segmentation.outer_margin_mm:
            reach = self.path.radius_mm + self.segmentation.outer_margin_mm
            raise ConfigError(
                f"crop.half_size_mm = {self.crop.half_size_mm}: must exceed path.radius_mm + "
                f"segmentation.outer_margin_mm ({reach})"
            )
        if self.segmentation.inner_margin_mm >= self.path.radius_mm:
            raise ConfigError(
                f"segmentation.inner_margin_mm = {self.segmentation.inner_margin_mm}: "
                "must be below path.radius_mm"
            )


# How the crop and the segmentation margins follow the path radius r (the shipped values are
# r = 4 mm's): the crop's half side is r plus the outer ring's room (1.5 mm, so the outer area
# keeps its width in mm); the margins keep the groove (0.5 mm wide, set by the burr, not by r)
# out of the inner and outer areas and scale with r down to MIN_MARGIN_MM. The fewest valid
# pixels an area needs scale with the area: the inner disc of a 2 mm window is a fifth of the
# egg's, and the bit and its shadow cover more of it (at 1500 px a press on a skull went
# without a valid frame for 0.5 s and tripped the vision watchdog).
DEFAULT_RADIUS_MM = drill_path.RADIUS_MM
CROP_BEYOND_PATH_MM = 1.5
MIN_MARGIN_MM = 0.5


def _inner_area(radius_mm: float, seg: SegmentationConfig) -> float:
    return math.pi * max(radius_mm - seg.inner_margin_mm, 0.0) ** 2


def _outer_area(radius_mm: float, config: DetectorConfig) -> float:
    reach = radius_mm + config.segmentation.outer_margin_mm
    return max((2 * config.crop.half_size_mm) ** 2 - math.pi * reach**2, 1e-9)


def for_radius(config: DetectorConfig, radius_mm: float) -> DetectorConfig:
    """``config`` for a drilling circle of ``radius_mm`` (in place; returned): path.radius_mm,
    crop.half_size_mm, the segmentation margins and the classifier's least pixel counts derived
    from the radius where they are the shipped defaults, kept where a file set them otherwise.
    At r = 4 mm nothing changes."""
    if radius_mm <= 0:
        raise ConfigError(f"path.radius_mm = {radius_mm!r}: must be > 0")
    d = DetectorConfig()
    scale = radius_mm / DEFAULT_RADIUS_MM
    seg = config.segmentation
    if config.crop.half_size_mm == d.crop.half_size_mm:
        config.crop.half_size_mm = radius_mm + CROP_BEYOND_PATH_MM
    if seg.inner_margin_mm == d.segmentation.inner_margin_mm:
        seg.inner_margin_mm = max(MIN_MARGIN_MM, d.segmentation.inner_margin_mm * scale)
    if seg.outer_margin_mm == d.segmentation.outer_margin_mm:
        seg.outer_margin_mm = max(MIN_MARGIN_MM, d.segmentation.outer_margin_mm * scale)
    cls, dc = config.classifier, d.classifier
    if cls.min_inner_px == dc.min_inner_px:
        ratio = _inner_area(radius_mm, seg) / _inner_area(DEFAULT_RADIUS_MM, d.segmentation)
        cls.min_inner_px = max(1, round(dc.min_inner_px * min(ratio, 1.0)))
    if cls.min_outer_px == dc.min_outer_px:
        ratio = _outer_area(radius_mm, config) / _outer_area(DEFAULT_RADIUS_MM, d)
        cls.min_outer_px = max(1, round(dc.min_outer_px * min(ratio, 1.0)))
    config.path.radius_mm = float(radius_mm)
    config.validate()
    return config


def load_detector_config(path: str | Path | None = None) -> DetectorConfig:
    """The detector settings from ``path`` over the defaults (the defaults when None)."""
    return load_toml(DetectorConfig, path)
