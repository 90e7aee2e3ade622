"""The MSCS stereo calibration and its YAML file: the one Python writer and reader of the format.

The file is what ``ards calibrate`` writes on a real rig and the simulator writes for its own:
an OpenCV FileStorage YAML with K1, D1, K2, D2, R, T (x2 = R x1 + T, mm), image_width,
image_height, T_task_cam (4x4, maps left-camera coordinates to the task frame) and, from a
calibration session, rms_px (its RMS reprojection error). The C++ vision core reads it
(``host_cpp``, ``ards.vision.StereoCalibration.load``); Python code reads and writes it only here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

MATRICES = ("K1", "D1", "K2", "D2", "R")


@dataclass
class MscsCalibration:
    """A stereo calibration, as stored in the YAML the vision core reads."""

    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray  # x2 = R x1 + T
    T: np.ndarray  # mm, shape (3, 1)
    image_size: tuple[int, int]  # (width, height)
    T_task_cam: np.ndarray  # 4x4: task <- left camera
    rms_px: float | None = None  # RMS reprojection error of the session that made it, if any

    @property
    def baseline_mm(self) -> float:
        return float(np.linalg.norm(self.T))

    def camera_pose(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(R_task_cam, centre_task) of camera 0 (left) or 1 (right)."""
        r1 = self.T_task_cam[:3, :3]
        c1 = self.T_task_cam[:3, 3]
        if index == 0:
            return r1.copy(), c1.copy()
        # x1 = R^T (x2 - T): camera 2's centre is x1 = -R^T T, its axes R^T.
        r_c1_c2 = self.R.T
        c2_in_1 = (-self.R.T @ self.T).ravel()
        return r1 @ r_c1_c2, r1 @ c2_in_1 + c1

    def intrinsics(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        return (self.K1, self.D1) if index == 0 else (self.K2, self.D2)

    def project(self, index: int, points_task: np.ndarray) -> np.ndarray:
        """Pixel positions (N, 2) of task-frame points (N, 3) in camera ``index`` (distorted)."""
        r_tc, c = self.camera_pose(index)
        r_ct = r_tc.T
        rvec, _ = cv2.Rodrigues(r_ct)
        tvec = -r_ct @ c
        k, d = self.intrinsics(index)
        px, _ = cv2.projectPoints(
            np.asarray(points_task, np.float64).reshape(-1, 1, 3), rvec, tvec, k, d
        )
        return px.reshape(-1, 2)

    def write_yaml(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
        try:
            for name in MATRICES:
                fs.write(name, np.asarray(getattr(self, name), np.float64))
            fs.write("T", np.asarray(self.T, np.float64).reshape(3, 1))
            fs.write("image_width", int(self.image_size[0]))
            fs.write("image_height", int(self.image_size[1]))
            fs.write("T_task_cam", np.asarray(self.T_task_cam, np.float64))
            if self.rms_px is not None:
                fs.write("rms_px", float(self.rms_px))
        finally:
            fs.release()
        return p

    @classmethod
    def read_yaml(cls, path: str | Path) -> MscsCalibration:
        p = Path(path)
        if not p.exists():
            raise FileNotFoundError(f"calibration file {p} does not exist")
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
        try:

            def mat(name: str) -> np.ndarray:
                node = fs.getNode(name)
                if node.empty():
                    raise ValueError(f"{p}: calibration has no {name}")
                return node.mat()

            rms = fs.getNode("rms_px")
            return cls(
                K1=mat("K1"),
                D1=mat("D1").reshape(1, -1),
                K2=mat("K2"),
                D2=mat("D2").reshape(1, -1),
                R=mat("R"),
                T=mat("T").reshape(3, 1),
                image_size=(
                    int(fs.getNode("image_width").real()),
                    int(fs.getNode("image_height").real()),
                ),
                T_task_cam=mat("T_task_cam"),
                rms_px=None if rms.empty() else float(rms.real()),
            )
        finally:
            fs.release()
