"""The supervisor's ``rate()``: the latest overview frame through the CNN, as both runtimes use it.

Points hidden by the drill's shank (in plan, from the tip position in ARM_STATE) keep their last
level: the CNN cannot see their groove.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ards.completion.calibration import OverviewCalibration, sample_points_px
from ards.completion.occlusion import points_clear_of_tool
from ards.completion.rater import CompletionRater


class LiveRater:
    def __init__(
        self,
        read_image: Callable[[], np.ndarray | None],
        calib: OverviewCalibration,
        tip_mm: Callable[[], object],
        rater: CompletionRater | None = None,
    ) -> None:
        self.read_image = read_image
        self.points = sample_points_px(calib)
        self.radius_mm, self.num_points = calib.radius_mm, calib.num_points
        self.tip_mm = tip_mm
        self.rater = rater or CompletionRater()
        self.previous = np.zeros(len(self.points))
        self.ratings = 0
        self.wall_s = 0.0
        self.missing_frames = 0

    def __call__(self) -> list[float]:
        t0 = time.perf_counter()
        image = self.read_image()
        if image is None:  # no new frame: keep the last levels rather than invent new ones
            self.missing_frames += 1
            return [float(v) for v in self.previous]
        levels = self.rater.rate(image, self.points, self.radius_mm)
        tip = np.asarray(self.tip_mm(), dtype=float)
        clear = points_clear_of_tool(
            tip, self.radius_mm, self.num_points, patch_side_mm=self.rater.spec.side_mm
        )
        levels = np.where(clear, levels, self.previous)
        self.previous[:] = levels
        self.ratings += 1
        self.wall_s += time.perf_counter() - t0
        return [float(v) for v in levels]
