"""The scene's task-frame grid (mm, z up, origin at the drilling circle's centre).

The stereo scene lives on it: a height map (float32 mm) and a colour map (uint8 BGR, the shell
as seen from above), both of which may change every frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ards.vision.mscs_calibration import MscsCalibration

from sim_devices.rendering.mscs_rig import pixel_rays


@dataclass(frozen=True)
class TaskGrid:
    """A regular task-frame grid: cell (row i, column j) is at x = x0 + j res, y = y0 + i res."""

    x0_mm: float
    y0_mm: float
    res_mm: float
    shape: tuple[int, int]  # (rows, cols)

    @classmethod
    def covering(
        cls, calib: MscsCalibration, res_mm: float = 0.02, margin_mm: float = 2.0
    ) -> TaskGrid:
        """A grid covering what both cameras see of the plane z = 0, plus a margin."""
        w, h = calib.image_size
        corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float64)
        pts = []
        for cam in (0, 1):
            origin, dirs = pixel_rays(calib, cam, corners)
            t = -origin[2] / dirs[:, 2]
            pts.append(origin[None, :2] + t[:, None] * dirs[:, :2])
        xy = np.concatenate(pts)
        lo = xy.min(axis=0) - margin_mm
        hi = xy.max(axis=0) + margin_mm
        cols = math.ceil((hi[0] - lo[0]) / res_mm) + 1
        rows = math.ceil((hi[1] - lo[1]) / res_mm) + 1
        return cls(float(lo[0]), float(lo[1]), res_mm, (rows, cols))

    def coords(self) -> tuple[np.ndarray, np.ndarray]:
        """x (1, cols) and y (rows, 1) of the cells, mm, for broadcasting."""
        rows, cols = self.shape
        x = (self.x0_mm + self.res_mm * np.arange(cols, dtype=np.float64))[None, :]
        y = (self.y0_mm + self.res_mm * np.arange(rows, dtype=np.float64))[:, None]
        return x, y
