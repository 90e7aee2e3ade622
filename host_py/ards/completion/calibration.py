"""The overview camera's calibration: a pinhole model from the task plane (mm) to 4K pixels.

A real rig calibrates its overview camera once (intrinsics from a chessboard, the task-frame
pose from the robot touching fiducials) and saves this file; the simulator writes the same
file for each simulated egg. The supervisor reads the 32 sample points' pixel positions
through it (``sample_points_px``).

File format (JSON, ``"format": "ards.overview_calibration"``, ``"version": 1``)::

    {"format": "ards.overview_calibration", "version": 1,
     "image_size": [3840, 2160],                    # width, height in pixels
     "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],    # pixels
     "dist": [k1, k2, p1, p2, k3],                  # OpenCV distortion model
     "rvec_task_to_cam": [rx, ry, rz],              # Rodrigues vector, task frame -> camera
     "tvec_task_to_cam_mm": [tx, ty, tz],           # task origin in the camera frame, mm
     "path": {"radius_mm": 4.0, "num_points": 32}}  # the drilling circle it was made for

Task frame: mm, z up, origin at the centre of the drilling circle on the egg surface.
Sample points: ards.drill_path (evenly spaced by angle, point 0 at +x, counter-clockwise).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ards import drill_path

FORMAT = "ards.overview_calibration"
VERSION = 1


class CalibrationError(ValueError):
    """An overview calibration file is missing, malformed or inconsistent (names the file)."""


@dataclass
class OverviewCalibration:
    """Pinhole camera (OpenCV conventions) looking down at the task plane."""

    image_size: tuple[int, int] = (3840, 2160)  # width, height
    K: np.ndarray = field(default_factory=lambda: np.eye(3))
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    rvec: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tvec_mm: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 500.0]))
    radius_mm: float = drill_path.RADIUS_MM
    num_points: int = drill_path.NUM_POINTS

    @property
    def width(self) -> int:
        return int(self.image_size[0])

    @property
    def height(self) -> int:
        return int(self.image_size[1])

    def rotation(self) -> np.ndarray:
        """R (3x3) with p_cam = R p_task + t."""
        import cv2

        R, _ = cv2.Rodrigues(np.asarray(self.rvec, dtype=np.float64).reshape(3, 1))
        return R

    def homography(self) -> np.ndarray:
        """H (3x3) mapping task-plane (x, y, 1) at z = 0 to homogeneous pixels (no distortion)."""
        R = self.rotation()
        Rt = np.column_stack([R[:, 0], R[:, 1], np.asarray(self.tvec_mm, dtype=np.float64)])
        return np.asarray(self.K, dtype=np.float64) @ Rt

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """Task-frame points (N, 2) on z = 0 or (N, 3) -> pixels (N, 2), distortion included."""
        import cv2

        pts = np.asarray(points_mm, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise ValueError(f"points_mm must have shape (N, 2) or (N, 3), got {pts.shape}")
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.zeros(len(pts))])
        px, _ = cv2.projectPoints(
            pts.reshape(-1, 1, 3),
            np.asarray(self.rvec, dtype=np.float64),
            np.asarray(self.tvec_mm, dtype=np.float64),
            np.asarray(self.K, dtype=np.float64),
            np.asarray(self.dist, dtype=np.float64),
        )
        return px.reshape(-1, 2)

    def pixels_per_mm(self) -> float:
        """Mean scale at the task origin (for sizing patches and overlays)."""
        p = self.project(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
        return float(0.5 * (np.linalg.norm(p[1] - p[0]) + np.linalg.norm(p[2] - p[0])))

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "image_size": [self.width, self.height],
            "K": np.asarray(self.K, dtype=float).tolist(),
            "dist": np.asarray(self.dist, dtype=float).ravel().tolist(),
            "rvec_task_to_cam": np.asarray(self.rvec, dtype=float).ravel().tolist(),
            "tvec_task_to_cam_mm": np.asarray(self.tvec_mm, dtype=float).ravel().tolist(),
            "path": {"radius_mm": float(self.radius_mm), "num_points": int(self.num_points)},
        }

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return p

    @classmethod
    def from_dict(cls, data: dict, where: str = "calibration") -> OverviewCalibration:
        def fail(msg: str) -> CalibrationError:
            return CalibrationError(f"{where}: {msg}")

        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise fail(f'not an overview calibration (expected "format": "{FORMAT}")')
        if data.get("version") != VERSION:
            raise fail(f"version = {data.get('version')!r}: this ARDS reads version {VERSION}")
        try:
            size = tuple(int(v) for v in data["image_size"])
            K = np.asarray(data["K"], dtype=np.float64)
            dist = np.asarray(data.get("dist", [0.0] * 5), dtype=np.float64).ravel()
            rvec = np.asarray(data["rvec_task_to_cam"], dtype=np.float64).ravel()
            tvec = np.asarray(data["tvec_task_to_cam_mm"], dtype=np.float64).ravel()
            path = data.get("path", {})
            radius = float(path.get("radius_mm", drill_path.RADIUS_MM))
            num = int(path.get("num_points", drill_path.NUM_POINTS))
        except KeyError as exc:
            raise fail(f"missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise fail(f"bad value: {exc}") from None
        checks = [
            (
                len(size) == 2 and min(size) > 0,
                f"image_size = {list(size)}: expected [width, height]",
            ),
            (K.shape == (3, 3), f"K has shape {K.shape}: expected 3x3"),
            (dist.size in (4, 5, 8, 12, 14), f"dist has {dist.size} values"),
            (rvec.shape == (3,), "rvec_task_to_cam: expected 3 values"),
            (tvec.shape == (3,), "tvec_task_to_cam_mm: expected 3 values"),
            (radius > 0 and num >= 3, f"path = {path!r}: need radius_mm > 0, num_points >= 3"),
        ]
        for ok, msg in checks:
            if not ok:
                raise fail(msg)
        return cls(size, K, dist, rvec, tvec, radius, num)  # type: ignore[arg-type]

    @classmethod
    def load(cls, path: str | Path) -> OverviewCalibration:
        p = Path(path)
        try:
            data = json.loads(p.read_text())
        except FileNotFoundError:
            raise CalibrationError(f"overview calibration {p} does not exist") from None
        except json.JSONDecodeError as exc:
            raise CalibrationError(f"{p}: not valid JSON: {exc}") from None
        return cls.from_dict(data, str(p))


def sample_points_px(calib: OverviewCalibration) -> np.ndarray:
    """Pixel positions (num_points, 2) of the path's sample points in the overview image."""
    return calib.project(drill_path.sample_points(calib.radius_mm, calib.num_points))
