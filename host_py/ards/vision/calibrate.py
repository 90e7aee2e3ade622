"""Stereo calibration of the MSCS from chessboard views (``ards calibrate``).

Per view, the chessboard's inner corners are found in both images (OpenCV's classic detector,
the sector-based one as a fallback, then cornerSubPix); views where either image fails are
skipped and reported. Each camera is calibrated alone first (k1 only: a long macro lens has
little distortion, and more terms are not observable in a 3-degree field), then the pair with
the intrinsics fixed, which gives R and T. The RMS reprojection error is reported and a
calibration above ``max_rms_px`` is refused. The camera-to-task transform comes from one view
(``task_view``): the board lying where the egg will be, task origin at the board's centre, x
along its columns, z up towards the camera.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from ards.vision.mscs_calibration import MscsCalibration

log = logging.getLogger(__name__)


class CalibrationError(ValueError):
    """The views do not give a calibration (too few usable views, or the error is too high)."""


@dataclass
class StereoCalibrationResult(MscsCalibration):
    """A calibration (``write_yaml`` writes it, with its RMS error) and how it was obtained."""

    rms_left_px: float = math.nan
    rms_right_px: float = math.nan
    views_used: list[str] = field(default_factory=list)
    views_skipped: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        return {
            "rms_px": self.rms_px,
            "rms_left_px": self.rms_left_px,
            "rms_right_px": self.rms_right_px,
            "baseline_mm": self.baseline_mm,
            "image_size": list(self.image_size),
            "focal_px": [float(self.K1[0, 0]), float(self.K2[0, 0])],
            "views_used": len(self.views_used),
            "views_skipped": self.views_skipped,
        }


def board_points(cols: int, rows: int, square_mm: float) -> np.ndarray:
    """Inner-corner coordinates in the board frame (mm), row-major as OpenCV returns them."""
    j, i = np.mgrid[0:rows, 0:cols]
    pts = np.stack([i.ravel() * square_mm, j.ravel() * square_mm, np.zeros(i.size)], axis=1)
    return pts.astype(np.float32)


def find_corners(image: np.ndarray, cols: int, rows: int) -> np.ndarray | None:
    """Sub-pixel inner corners (N x 1 x 2 float32) or None when the board is not found."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    ok, corners = cv2.findChessboardCorners(grey, (cols, rows), flags=flags)
    if not ok:
        # The sector-based detector finds boards the classic one misses (blur, strong tilt).
        ok, corners = cv2.findChessboardCornersSB(
            grey, (cols, rows), flags=cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        if not ok:
            return None
    # Refine in a window of about a third of a square (squares are tens of pixels here).
    pts = corners.astype(np.float32).reshape(-1, 1, 2)
    spacing = float(np.median(np.linalg.norm(np.diff(pts[:cols, 0], axis=0), axis=1)))
    win = int(np.clip(spacing / 3, 3, 15))
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    return cv2.cornerSubPix(grey, pts, (win, win), (-1, -1), crit)


def _task_from_board(rvec: np.ndarray, tvec: np.ndarray, cols: int, rows: int, square_mm: float):
    """T_task_cam for the task frame on the board: origin at its centre, x along columns, z to the
    camera (board y flipped, so the frame stays right-handed)."""
    r_cb, _ = cv2.Rodrigues(rvec)
    centre = np.array([(cols - 1) * square_mm / 2, (rows - 1) * square_mm / 2, 0.0])
    m = np.diag([1.0, -1.0, -1.0])
    t = np.eye(4)
    t[:3, :3] = m @ r_cb.T
    t[:3, 3] = -(m @ r_cb.T @ tvec.ravel()) - m @ centre
    return t


def calibrate_stereo(
    left: Sequence[np.ndarray],
    right: Sequence[np.ndarray],
    cols: int,
    rows: int,
    square_mm: float,
    *,
    names: Sequence[str] | None = None,
    task_view: int = 0,
    max_rms_px: float = 1.0,
    min_views: int = 6,
    progress: Callable[[str], None] | None = None,
) -> StereoCalibrationResult:
    """Calibrate the pair from views of a ``cols`` x ``rows`` (inner corners) chessboard."""
    if len(left) != len(right):
        raise CalibrationError(f"{len(left)} left images but {len(right)} right images")
    names = list(names) if names is not None else [f"view {i}" for i in range(len(left))]
    size = (int(left[0].shape[1]), int(left[0].shape[0]))
    obj = board_points(cols, rows, square_mm)
    objs, pts_l, pts_r, used, skipped = [], [], [], [], []
    for k, (a, b) in enumerate(zip(left, right)):
        if (a.shape[1], a.shape[0]) != size or (b.shape[1], b.shape[0]) != size:
            raise CalibrationError(f"{names[k]}: image size differs from the first view's {size}")
        ca, cb = find_corners(a, cols, rows), find_corners(b, cols, rows)
        if progress:
            progress(f"{names[k]}: {'ok' if ca is not None and cb is not None else 'no board'}")
        if ca is None or cb is None:
            skipped.append(names[k])
            continue
        objs.append(obj)
        pts_l.append(ca)
        pts_r.append(cb)
        used.append(names[k])
    if len(used) < min_views:
        raise CalibrationError(
            f"the board was found in {len(used)} view pairs, at least {min_views} are needed"
        )
    if not 0 <= task_view < len(left) or names[task_view] not in used:
        raise CalibrationError(f"task view {task_view} is not a usable view")
    flags = cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rms_l, k1, d1, rvecs, tvecs = cv2.calibrateCamera(
        objs, pts_l, size, None, None, flags=flags, criteria=crit
    )
    rms_r, k2, d2, _, _ = cv2.calibrateCamera(
        objs, pts_r, size, None, None, flags=flags, criteria=crit
    )
    rms, k1, d1, k2, d2, r, t, _, _ = cv2.stereoCalibrate(
        objs, pts_l, pts_r, k1, d1, k2, d2, size, flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit
    )
    if not np.isfinite(rms) or rms > max_rms_px:
        raise CalibrationError(
            f"RMS reprojection error {rms:.3f} px is above the bound {max_rms_px} px"
        )
    idx = used.index(names[task_view])
    t_task_cam = _task_from_board(rvecs[idx], tvecs[idx], cols, rows, square_mm)
    log.info("stereo calibration: rms %.3f px, baseline %.3f mm", rms, float(np.linalg.norm(t)))
    return StereoCalibrationResult(
        K1=k1,
        D1=d1.reshape(1, -1),
        K2=k2,
        D2=d2.reshape(1, -1),
        R=r,
        T=t.reshape(3, 1),
        image_size=size,
        T_task_cam=t_task_cam,
        rms_px=float(rms),
        rms_left_px=float(rms_l),
        rms_right_px=float(rms_r),
        views_used=used,
        views_skipped=skipped,
    )
