"""A chessboard target seen through the simulated MSCS (``ards calibrate`` tests, a simulated
calibration session)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from ards.vision.mscs_calibration import MscsCalibration

from sim_devices.rendering.mscs_rig import rotation


@dataclass(frozen=True)
class BoardPose:
    """A chessboard's pose in the task frame: rotation (degrees about x, y, z) and its centre."""

    rot_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    centre_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def rotation(self) -> np.ndarray:
        a, b, c = (math.radians(v) for v in self.rot_deg)
        return rotation("z", c) @ rotation("y", b) @ rotation("x", a)


class ChessboardRenderer:
    """Renders a chessboard target through a calibration.

    Each pixel's undistorted normalised coordinates are computed once per rig; a view then maps
    them onto the board plane with one homography and samples a finely drawn board texture.
    """

    TEXEL_PER_SQUARE = 32

    def __init__(self, calib: MscsCalibration) -> None:
        self.calib = calib
        w, h = calib.image_size
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pix = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        self._norm = []
        for cam in (0, 1):
            k, d = calib.intrinsics(cam)
            n = cv2.undistortPoints(pix, k, d, criteria=crit).reshape(h, w, 2)
            self._norm.append(n.astype(np.float32))

    def _texture(self, cols: int, rows: int) -> np.ndarray:
        t = self.TEXEL_PER_SQUARE
        squares = (np.add.outer(np.arange(rows + 1), np.arange(cols + 1)) % 2).astype(np.float32)
        board = np.kron(1.0 - squares, np.ones((t, t), np.float32)) * 200.0 + 28.0
        tex = np.full(((rows + 3) * t, (cols + 3) * t), 228.0, np.float32)  # white margin
        tex[t:-t, t:-t] = board
        return cv2.GaussianBlur(tex, (0, 0), 0.7)

    def render(
        self,
        pose: BoardPose,
        cols: int = 9,
        rows: int = 6,
        square_mm: float = 1.5,
        *,
        noise_sigma: float = 1.0,
        seed: int = 0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Left and right images of a chessboard with ``cols`` x ``rows`` inner corners.

        Board frame: inner corner (i, j) at ((i - (cols-1)/2) S, (j - (rows-1)/2) S, 0), rotated
        by ``pose.rotation()`` and moved to ``pose.centre_mm`` (task frame); a white margin of
        one square surrounds the board, the background is dark grey.
        """
        rng = np.random.default_rng(seed)
        tex = self._texture(cols, rows)
        t = float(self.TEXEL_PER_SQUARE)
        r_tb = pose.rotation()
        c_t = np.asarray(pose.centre_mm, np.float64)
        # Texture pixel (tu, tv) <- board point: tu = (x / S + (cols + 1) / 2 + 1) t, likewise tv.
        tex_from_board = np.array(
            [
                [t / square_mm, 0.0, ((cols + 1) / 2.0 + 1.0) * t - 0.5],
                [0.0, t / square_mm, ((rows + 1) / 2.0 + 1.0) * t - 0.5],
                [0.0, 0.0, 1.0],
            ]
        )
        out = []
        for cam in (0, 1):
            r_tc, centre = self.calib.camera_pose(cam)
            # Board (x, y, 0) -> camera: X = R_ct (R_tb [x y 0] + c_t - C).
            r_ct = r_tc.T
            m = r_ct @ r_tb
            cam_from_board = np.column_stack([m[:, 0], m[:, 1], r_ct @ (c_t - centre)])
            hmat = tex_from_board @ np.linalg.inv(cam_from_board)  # normalised image -> texture
            maps = cv2.perspectiveTransform(self._norm[cam], hmat)
            img = cv2.remap(
                tex,
                maps[..., 0],
                maps[..., 1],
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=90.0,
            )
            img += rng.standard_normal(img.shape, dtype=np.float32) * noise_sigma
            grey = np.clip(img, 0, 255).astype(np.uint8)
            out.append(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
        return out[0], out[1]


def calibration_poses(n: int = 16, seed: int = 0) -> list[BoardPose]:
    """Board poses a careful operator would use: tilted 15..35 degrees, spread over the field."""
    rng = np.random.default_rng(seed)
    poses = []
    for i in range(n):
        tilt = 15.0 + 20.0 * ((i % 4) / 3.0)
        az = 2 * math.pi * i / n + rng.uniform(-0.3, 0.3)
        rx = tilt * math.cos(az)
        ry = tilt * math.sin(az)
        rz = rng.uniform(-25, 25)
        centre = (rng.uniform(-4, 4), rng.uniform(-2, 2), rng.uniform(-2, 2))
        poses.append(BoardPose((rx, ry, rz), centre))
    return poses
