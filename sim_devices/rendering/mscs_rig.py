"""The simulated MSCS (microscopic stereo camera system): its rig spec and its calibration.

The rig (``MscsRigSpec``, defaults chosen for ARDS and stated here once):

* two 960 x 540 cameras, focal length 16000 px (a 30 x 16.9 mm field at 500 mm, 0.031 mm/px);
* baseline 120 mm, both cameras converged on the task origin from 500 mm above it, so one pixel
  of disparity is about 0.13 mm of depth (Z^2 / (f B));
* small, deliberate imperfections (focal lengths, principal points, lens distortion and a
  fraction of a degree of relative rotation differ between the cameras), so that rectification
  does real work.

``simulated_calibration`` is the calibration a perfect ``ards calibrate`` would recover, an
``ards.vision.mscs_calibration.MscsCalibration`` (the file format and its one writer and reader
live there); the renderers derive both cameras from that object alone, so the images are
consistent with the file by construction. ``pixel_rays`` gives the rays through its pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from ards.vision.mscs_calibration import MscsCalibration

IMAGE_WIDTH = 960
IMAGE_HEIGHT = 540


@dataclass(frozen=True)
class MscsRigSpec:
    """Geometry of the simulated MSCS. Defaults: the ARDS rig (see the module docstring)."""

    width: int = IMAGE_WIDTH
    height: int = IMAGE_HEIGHT
    focal_px: float = 16000.0
    baseline_mm: float = 120.0
    working_distance_mm: float = 500.0  # height of the rig's centre above the task origin
    # Imperfections of the right camera relative to the left (realistic, small).
    focal2_ratio: float = 1.0025
    principal1_offset_px: tuple[float, float] = (3.0, -2.0)
    principal2_offset_px: tuple[float, float] = (-4.0, 3.5)
    dist1: tuple[float, float, float, float, float] = (1.5, 0.0, 0.0, 0.0, 0.0)
    dist2: tuple[float, float, float, float, float] = (-1.0, 0.0, 0.0, 0.0, 0.0)
    rot_error_deg: tuple[float, float, float] = (0.06, -0.05, 0.12)  # right camera, about x, y, z
    rig_yaw_deg: float = 0.0  # rotation of the whole rig about the task z axis


def rotation(axis: str, angle: float) -> np.ndarray:
    """The rotation by ``angle`` (rad) about the task axis ``axis`` ("x", "y" or "z")."""
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def simulated_calibration(spec: MscsRigSpec | None = None) -> MscsCalibration:
    """The calibration of the simulated MSCS (the ground truth a perfect calibration recovers)."""
    s = spec or MscsRigSpec()
    f = s.focal_px
    cx, cy = (s.width - 1) / 2.0, (s.height - 1) / 2.0
    k1 = np.array(
        [
            [f, 0, cx + s.principal1_offset_px[0]],
            [0, f, cy + s.principal1_offset_px[1]],
            [0, 0, 1],
        ]
    )
    f2 = f * s.focal2_ratio
    k2 = np.array(
        [
            [f2, 0, cx + s.principal2_offset_px[0]],
            [0, f2, cy + s.principal2_offset_px[1]],
            [0, 0, 1],
        ]
    )
    # Rig frame: x along the baseline (task x), y = -task y, z looking down (-task z).
    half = s.baseline_mm / 2.0
    toe = math.atan2(half, s.working_distance_mm)
    r_rig_c1 = rotation("y", toe)  # left camera turned towards +x, at rig x = -B/2
    err = [math.radians(a) for a in s.rot_error_deg]
    r_rig_c2 = (
        rotation("y", -toe) @ rotation("x", err[0]) @ rotation("y", err[1]) @ rotation("z", err[2])
    )
    c1_rig = np.array([-half, 0.0, 0.0])
    c2_rig = np.array([half, 0.0, 0.0])
    r_c2_c1 = r_rig_c2.T @ r_rig_c1
    t = r_rig_c2.T @ (c1_rig - c2_rig)
    r_task_rig = rotation("z", math.radians(s.rig_yaw_deg)) @ np.diag([1.0, -1.0, -1.0])
    t_task_cam = np.eye(4)
    t_task_cam[:3, :3] = r_task_rig @ r_rig_c1
    t_task_cam[:3, 3] = r_task_rig @ c1_rig + np.array([0.0, 0.0, s.working_distance_mm])
    return MscsCalibration(
        K1=k1,
        D1=np.array([s.dist1], np.float64),
        K2=k2,
        D2=np.array([s.dist2], np.float64),
        R=r_c2_c1,
        T=t.reshape(3, 1),
        image_size=(s.width, s.height),
        T_task_cam=t_task_cam,
    )


def write_simulated_calibration(path: str | Path, spec: MscsRigSpec | None = None) -> Path:
    """Write the simulated rig's calibration YAML (what ``ards depth --calib`` reads)."""
    return simulated_calibration(spec).write_yaml(path)


def pixel_rays(
    calib: MscsCalibration, cam: int, pixels: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Task-frame ray origin (3,) and unit directions (N, 3) through distorted pixels (N, 2)."""
    k, d = calib.intrinsics(cam)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    norm = cv2.undistortPoints(
        np.asarray(pixels, np.float64).reshape(-1, 1, 2), k, d, criteria=crit
    ).reshape(-1, 2)
    dirs_cam = np.concatenate([norm, np.ones((norm.shape[0], 1))], axis=1)
    r_tc, c = calib.camera_pose(cam)
    dirs = dirs_cam @ r_tc.T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return c, dirs
