"""Ground-truth depth of the stereo scene (tests and the scorer only; host_py never imports it)."""

from __future__ import annotations

import cv2
import numpy as np

from sim_devices.rendering.stereo import StereoRenderer


def true_depth_rectified(
    renderer: StereoRenderer,
    height: np.ndarray | None,
    r_rect: np.ndarray,
    p_rect: np.ndarray,
    roi: tuple[int, int, int, int] | None = None,
    iterations: int = 6,
) -> np.ndarray:
    """True depth (mm, Z in the left rectified camera) of each rectified left pixel.

    ``r_rect`` (3x3) rotates left-camera coordinates into the rectified frame and ``p_rect``
    (3x4) is the rectified projection, as ``cv2.stereoRectify`` returns them (R1, P1). ``roi``
    (x, y, w, h) limits the map to that part of the rectified image.
    """
    calib = renderer.calib
    x0, y0, w, h = (0, 0, *calib.image_size) if roi is None else roi
    grid = renderer.grid
    hmap = renderer.base if height is None else np.ascontiguousarray(height, np.float32)
    u, v = np.meshgrid(
        np.arange(x0, x0 + w, dtype=np.float64), np.arange(y0, y0 + h, dtype=np.float64)
    )
    fx, fy, cx, cy = p_rect[0, 0], p_rect[1, 1], p_rect[0, 2], p_rect[1, 2]
    rays_rect = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1)
    r_tc, origin = calib.camera_pose(0)
    r_task_rect = r_tc @ np.asarray(r_rect, np.float64).T
    dirs = rays_rect @ r_task_rect.T  # not unit: t is then the rectified Z directly
    t = -origin[2] / dirs[..., 2]
    for _ in range(iterations):
        gx = ((origin[0] + t * dirs[..., 0] - grid.x0_mm) / grid.res_mm).astype(np.float32)
        gy = ((origin[1] + t * dirs[..., 1] - grid.y0_mm) / grid.res_mm).astype(np.float32)
        hz = cv2.remap(hmap, gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        t = (hz.astype(np.float64) - origin[2]) / dirs[..., 2]
    return t.astype(np.float32)
