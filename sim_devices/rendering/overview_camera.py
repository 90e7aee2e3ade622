"""The simulated 4K overview camera's model: the nominal camera and the variation between eggs.

Camera model: ``ards.completion.calibration.OverviewCalibration`` (a pinhole model saved as
JSON, the file a real rig would have too); ``random_camera`` adds the pose variation between
eggs.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from ards import drill_path
from ards.completion.calibration import OverviewCalibration

IMAGE_SIZE = (3840, 2160)  # width, height
PIXELS_PER_MM = 110.0  # 4K over a ~35 mm field, as with a 75 mm macro lens at ~500 mm
WORKING_DISTANCE_MM = 500.0


def default_camera() -> OverviewCalibration:
    """The nominal overview camera: straight down, task x to the right, task y up the image."""
    w, h = IMAGE_SIZE
    f = PIXELS_PER_MM * WORKING_DISTANCE_MM
    K = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
    rvec = np.array([math.pi, 0.0, 0.0])  # 180 deg about x: camera z looks down, image y = -task y
    return OverviewCalibration(
        IMAGE_SIZE, K, np.zeros(5), rvec, np.array([0.0, 0.0, WORKING_DISTANCE_MM])
    )


def random_camera(
    rng: np.random.Generator,
    pixels_per_mm: float = PIXELS_PER_MM,
    radius_mm: float = drill_path.RADIUS_MM,
) -> OverviewCalibration:
    """The nominal camera with the variation between eggs and set-ups: the egg placed up to a
    few mm off centre, a few degrees of yaw and tilt, and +-3 % working distance.
    ``pixels_per_mm``: the lens's scale (a longer lens for a smaller specimen); ``radius_mm``:
    the drilling circle the calibration is made for."""
    w, h = IMAGE_SIZE
    dist_mm = WORKING_DISTANCE_MM * rng.uniform(0.97, 1.03)
    f = pixels_per_mm * WORKING_DISTANCE_MM * rng.uniform(0.99, 1.01)
    cx = (w - 1) / 2 + rng.normal(0, 8)
    cy = (h - 1) / 2 + rng.normal(0, 8)
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    yaw = rng.uniform(-math.radians(12), math.radians(12))
    tilt = rng.normal(0, math.radians(2.0), size=2)
    R_down, _ = cv2.Rodrigues(np.array([math.pi, 0.0, 0.0]))
    R_yaw, _ = cv2.Rodrigues(np.array([0.0, 0.0, yaw]))
    R_tilt, _ = cv2.Rodrigues(np.array([tilt[0], tilt[1], 0.0]))
    R = R_tilt @ R_down @ R_yaw
    rvec, _ = cv2.Rodrigues(R)
    # Where the task origin sits in the camera's view, mm (less off centre in a zoomed view).
    offset = rng.normal(0, 1.2, size=2) * min(1.0, PIXELS_PER_MM / pixels_per_mm)
    tvec = np.array([offset[0], offset[1], dist_mm])
    return OverviewCalibration(
        IMAGE_SIZE, K, np.zeros(5), rvec.ravel(), tvec, radius_mm=float(radius_mm)
    )
