"""Completion Level Recognition (paper, section 4.1): a small CNN rates the completion level
(groove depth / local shell thickness, 0..1) of the 32 sample points on the drilling path from
the 4K overview image.

    rater = CompletionRater()                       # the shipped model, onnxruntime, 2 threads
    points = sample_points_px(OverviewCalibration.load("overview.json"))
    levels = rater.rate(frame_bgr, points)          # (32,) in 0..1, one batch per frame
    ok = points_clear_of_tool(tip_mm)               # False where the drill hides a point

Training (``ards completion train``) needs the optional ``train`` extra (torch, onnx); inference
needs only onnxruntime.
"""

from __future__ import annotations

from ards.completion.calibration import (
    CalibrationError,
    OverviewCalibration,
    sample_points_px,
)
from ards.completion.dataset import (
    DatasetError,
    DatasetWriter,
    Sample,
    read_dataset,
    write_dataset,
)
from ards.completion.metrics import band_metrics
from ards.completion.occlusion import points_clear_of_tool
from ards.completion.patches import PatchSpec, extract_patches
from ards.completion.rater import CompletionModelError, CompletionRater, default_model_path

__all__ = [
    "CalibrationError",
    "CompletionModelError",
    "CompletionRater",
    "DatasetError",
    "DatasetWriter",
    "OverviewCalibration",
    "PatchSpec",
    "Sample",
    "band_metrics",
    "default_model_path",
    "extract_patches",
    "points_clear_of_tool",
    "read_dataset",
    "sample_points_px",
    "write_dataset",
]
