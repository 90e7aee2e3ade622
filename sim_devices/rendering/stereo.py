"""The simulated MSCS (microscopic stereo camera system): calibration and a fast stereo renderer.

The rig (``MscsRigSpec``, defaults chosen for ARDS and stated here once):

* two 960 x 540 cameras, focal length 16000 px (a 30 x 16.9 mm field at 500 mm, 0.031 mm/px);
* baseline 120 mm, both cameras converged on the task origin from 500 mm above it, so one pixel
  of disparity is about 0.13 mm of depth (Z^2 / (f B));
* small, deliberate imperfections (focal lengths, principal points, lens distortion and a
  fraction of a degree of relative rotation differ between the cameras), so that rectification
  does real work.

The calibration (``MscsCalibration``) is what a real rig's ``ards calibrate`` writes: an OpenCV
FileStorage YAML with K1, D1, K2, D2, R, T (x2 = R x1 + T, mm), image_width, image_height and
T_task_cam (4x4, maps left-camera coordinates to the task frame). The renderer derives both
cameras from that object alone, so the images are consistent with the file by construction.

The scene lives on a task-frame grid (``TaskGrid``: mm, z up, origin at the drilling circle's
centre): a height map (float32 mm) and a colour map (uint8 BGR, the shell as seen from above).
Both may change every frame. ``StereoRenderer`` precomputes, once per calibration and base
surface, every pixel's ray and where it meets the base surface; a frame then refines each ray's
hit against the current height map with two fixed-point steps (each one ``cv2.remap``) and samples
the colour map with one more ``cv2.remap`` per image. The drill bit (a vertical cylinder ending at
the tip) and its shadow are drawn exactly (ray-cylinder and shadow-ray tests) inside their
bounding boxes only. Then lighting gain, optical blur and sensor noise.

Colour map guidance for scene authors: keep it band-limited (no detail sharper than about two
image pixels, 0.06 mm) as a real lens would; sharper detail aliases and costs depth precision.
``shell_texture`` makes a suitable one. Colours the default detector config expects (OpenCV HSV,
H 0..180): shell H 8..30, S >= 60, V >= 110; groove (exposed membrane) and drill bit have low
saturation (S < 50); the drill's shadow has V < 110.

Typical use::

    calib = simulated_calibration()
    calib.write_yaml("mscs.yaml")
    grid = TaskGrid.covering(calib)
    base = np.zeros(grid.shape, np.float32)
    renderer = StereoRenderer(calib, grid, base, seed=1)
    colour = shell_texture(grid, seed=1)
    left, right = renderer.render(height=base, colour=colour, noise_sigma=1.5)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

IMAGE_WIDTH = 960
IMAGE_HEIGHT = 540


# ---------------------------------------------------------------------------------------------
# Rig and calibration
# ---------------------------------------------------------------------------------------------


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


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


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
            for name in ("K1", "D1", "K2", "D2", "R"):
                fs.write(name, np.asarray(getattr(self, name), np.float64))
            fs.write("T", np.asarray(self.T, np.float64).reshape(3, 1))
            fs.write("image_width", int(self.image_size[0]))
            fs.write("image_height", int(self.image_size[1]))
            fs.write("T_task_cam", np.asarray(self.T_task_cam, np.float64))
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
            )
        finally:
            fs.release()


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
    r_rig_c1 = _rot("y", toe)  # left camera turned towards +x, at rig x = -B/2
    err = [math.radians(a) for a in s.rot_error_deg]
    r_rig_c2 = _rot("y", -toe) @ _rot("x", err[0]) @ _rot("y", err[1]) @ _rot("z", err[2])
    c1_rig = np.array([-half, 0.0, 0.0])
    c2_rig = np.array([half, 0.0, 0.0])
    r_c2_c1 = r_rig_c2.T @ r_rig_c1
    t = r_rig_c2.T @ (c1_rig - c2_rig)
    r_task_rig = _rot("z", math.radians(s.rig_yaw_deg)) @ np.diag([1.0, -1.0, -1.0])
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


# ---------------------------------------------------------------------------------------------
# Scene grid and textures
# ---------------------------------------------------------------------------------------------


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
            origin, dirs = _pixel_rays(calib, cam, corners)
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


def shell_texture(
    grid: TaskGrid,
    seed: int = 0,
    base_bgr: tuple[int, int, int] = (120, 165, 210),
    contrast: float = 0.22,
    feature_mm: float = 0.09,
) -> np.ndarray:
    """A band-limited eggshell-like colour map (uint8 BGR on ``grid``): speckle at two scales."""
    rng = np.random.default_rng(seed)
    rows, cols = grid.shape
    sig = max(feature_mm / grid.res_mm, 0.5)

    def smooth_noise(sigma: float) -> np.ndarray:
        # Large blurs are made at a reduced resolution and scaled up: same look, far cheaper.
        k = max(1, int(sigma // 3))
        small = rng.standard_normal((rows // k + 2, cols // k + 2), dtype=np.float32)
        small = cv2.GaussianBlur(small, (0, 0), sigma / k)
        out = (
            small if k == 1 else cv2.resize(small, None, fx=k, fy=k, interpolation=cv2.INTER_CUBIC)
        )
        out = np.ascontiguousarray(out[:rows, :cols])
        return out / (out.std() + 1e-9)

    fine = smooth_noise(sig)
    coarse = smooth_noise(4.0 * sig)
    hue = 0.04 * smooth_noise(6.0 * sig)
    shade = 1.0 + contrast * (0.8 * fine + 0.6 * coarse)
    out = np.empty((rows, cols, 3), np.float32)
    for c, b in enumerate(base_bgr):
        out[..., c] = b * shade * (1.0 + (c - 1) * hue)
    return np.clip(out, 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# Rays
# ---------------------------------------------------------------------------------------------


def _pixel_rays(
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


# A changed-region frame steps a window's hits again at once (up to height_iterations steps)
# while more than MOVING_SHARE of them moved by more than STEP_AGAIN_MM, and again in each of
# the next CATCH_UP_FRAMES frames while they move by more than CONVERGED_MM.
STEP_AGAIN_MM = 0.01
CONVERGED_MM = 0.001
MOVING_SHARE = 0.001
CATCH_UP_FRAMES = 4
# The window of the pixels that can see a grid region is found on blocks of this many pixels.
WINDOW_BLOCK_PX = 8
EMPTY_WINDOW = (slice(0, 0), slice(0, 0))


def union_regions(regions: list[tuple[slice, slice] | None]) -> tuple[slice, slice] | None:
    """The smallest (row slice, column slice) region holding ``regions``: image windows or grid
    regions; None and empty ones are skipped, one with unset bounds means all of it. None if
    nothing is left."""
    boxes = [b for b in regions if b is not None and (b[0].start is None or b[0].stop > b[0].start)]
    if not boxes:
        return None
    if any(b[0].start is None for b in boxes):
        return (slice(None), slice(None))
    return (
        slice(min(b[0].start for b in boxes), max(b[0].stop for b in boxes)),
        slice(min(b[1].start for b in boxes), max(b[1].stop for b in boxes)),
    )


# An image box (x0, x1, y0, y1, kind): what a changed-region frame redraws ("window", "shadow"
# or "drill").
Box = tuple[int, int, int, int, str]


@dataclass(frozen=True)
class DrillBit:
    """The drill bit: a vertical cylinder whose lower end is at ``tip_mm`` (task frame)."""

    tip_mm: tuple[float, float, float]
    radius_mm: float = 0.25
    length_mm: float = 15.0  # visible length above the tip (the chuck is out of view)


class _CameraPrecomp:
    """Per-camera, per-pixel ray data in grid units, computed once per calibration and base."""

    def __init__(self, calib: MscsCalibration, cam: int, grid: TaskGrid, base: np.ndarray):
        w, h = calib.image_size
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        origin, dirs = _pixel_rays(calib, cam, np.stack([u.ravel(), v.ravel()], axis=1))
        self.origin = origin
        self.dirs = dirs.reshape(h, w, 3).astype(np.float32)
        res = grid.res_mm
        self.ax = np.float32((origin[0] - grid.x0_mm) / res)
        self.ay = np.float32((origin[1] - grid.y0_mm) / res)
        self.bx = (self.dirs[..., 0] / res).astype(np.float32)
        self.by = (self.dirs[..., 1] / res).astype(np.float32)
        self.cz = np.float32(origin[2])
        self.inv_dz = (1.0 / self.dirs[..., 2]).astype(np.float32)
        # Hit with the base surface: fixed point t = (h(p(t)) - Cz) / dz from the plane z = 0.
        t = (-self.cz * self.inv_dz).astype(np.float32)
        for _ in range(12):
            gx, gy = self.grid_xy(t)
            hz = cv2.remap(base, gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            t_new = (hz - self.cz) * self.inv_dz
            done = float(np.max(np.abs(t_new - t)))
            t = t_new
            if done < 1e-5:
                break
        self.t0 = t
        self.gx0, self.gy0 = self.grid_xy(t)
        rows, cols = grid.shape
        if (
            self.gx0.min() < 1
            or self.gy0.min() < 1
            or self.gx0.max() > cols - 2
            or self.gy0.max() > rows - 2
        ):
            raise ValueError(
                f"camera {cam}'s view of the base surface leaves the scene grid "
                f"(grid columns 0..{cols - 1}, view {self.gx0.min():.0f}..{self.gx0.max():.0f}; "
                f"rows 0..{rows - 1}, view {self.gy0.min():.0f}..{self.gy0.max():.0f}); "
                "use TaskGrid.covering(calib)"
            )

    def grid_xy(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # cv2 arithmetic: threaded and about 3x faster than numpy temporaries at this size.
        gx = cv2.add(cv2.multiply(t, self.bx), float(self.ax))
        gy = cv2.add(cv2.multiply(t, self.by), float(self.ay))
        return gx, gy


class StereoRenderer:
    """Renders left/right BGR images of a task-grid scene through an ``MscsCalibration``.

    ``base_height`` (float32 mm on ``grid``) is the surface the per-pixel rays are precomputed
    against; per-frame height maps may differ from it by anything a fixed point converges on
    (flap deflection, a groove, a tilt of a few degrees). ``light_dir`` points towards the light
    (task frame) and sets the drill bit's shading and shadow.
    """

    def __init__(
        self,
        calib: MscsCalibration,
        grid: TaskGrid,
        base_height: np.ndarray,
        *,
        light_dir: tuple[float, float, float] = (-0.35, 0.25, 1.0),
        blur_sigma_px: float = 0.7,
        shadow_gain: float = 0.4,
        height_iterations: int = 2,
        seed: int = 0,
    ) -> None:
        base = np.ascontiguousarray(base_height, np.float32)
        if base.shape != grid.shape:
            raise ValueError(f"base_height has shape {base.shape}, grid is {grid.shape}")
        self.calib = calib
        self.grid = grid
        self.base = base
        self.cams = [_CameraPrecomp(calib, i, grid, base) for i in (0, 1)]
        light = np.asarray(light_dir, np.float64)
        self.light = light / np.linalg.norm(light)
        if self.light[2] <= 0.05:
            raise ValueError("light_dir must point upwards (z > 0)")
        self.blur_sigma_px = blur_sigma_px
        self.shadow_gain = shadow_gain
        self.height_iterations = height_iterations
        self.rng = np.random.default_rng(seed)
        self._noise: dict[float, np.ndarray] = {}
        # Per camera: the last full render (raw image, gain, noise) and its post-processed image
        # (made at the first changed-region render); the scene as of the last frame (raw image
        # without the bit, t and grid hits of every pixel), which changed-region frames update
        # where the scene changed; the pixels still converging after the last frame.
        self._last: dict[int, tuple[np.ndarray, float, float]] = {}
        self._last_out: dict[int, np.ndarray] = {}
        self._scene: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        # Per camera, the windows still catching up: (window, frames left) each.
        self._pending: dict[int, list[tuple[tuple[slice, slice], int]]] = {}
        self._windows: dict[tuple[int, ...], tuple[slice, slice]] = {}
        self._blocks: dict[int, tuple[np.ndarray, ...]] = {}
        self._shadow_k: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    # -- public ---------------------------------------------------------------------------------

    def reseed(self, seed: int) -> None:
        """Restart the noise sequence (the same seed gives the same frames again)."""
        self.rng = np.random.default_rng(seed)
        self._noise.clear()

    def render(
        self,
        colour: np.ndarray,
        height: np.ndarray | None = None,
        *,
        drill: DrillBit | None = None,
        gain: float = 1.0,
        noise_sigma: float = 0.0,
        changed: tuple[slice, slice] | None = None,
        refresh: tuple[slice, slice] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Left and right images (H x W x 3 uint8 BGR) of the scene.

        ``colour``: uint8 BGR on the grid; ``height``: float32 mm on the grid, None for the base
        surface; ``gain``: lighting gain (1 = nominal); ``noise_sigma``: sensor noise, grey levels.
        ``changed``: (row slice, column slice) of the grid outside which colour and height are
        what they were in the last frame; only the pixels that can see that region are ray
        traced anew (the fast path; the first frame is always a full render). Their hits start
        from the last frame's and take a fixed-point step (up to ``height_iterations`` while
        they move by more than STEP_AGAIN_MM): for a scene that changes a little from frame to
        frame (a flap pressed, a groove deepened) that tracks the surface closer than the same
        steps from the base surface would. While a window's hits still move by more than
        CONVERGED_MM they take a step in each of the next CATCH_UP_FRAMES frames too, changed or
        not, so a sudden change is caught up over a few frames.
        ``refresh``: the grid region whose pixels get this frame's lighting gain and noise
        (default: ``changed``). Outside it, the traced pixels and the drill bit's, the image,
        its gain and its noise are the last full render's.
        """
        if colour.shape[:2] != self.grid.shape or colour.ndim != 3 or colour.dtype != np.uint8:
            raise ValueError(f"colour must be uint8 {self.grid.shape} x 3, got {colour.shape}")
        if height is not None:
            height = np.ascontiguousarray(height, np.float32)
            if height.shape != self.grid.shape:
                raise ValueError(f"height has shape {height.shape}, grid is {self.grid.shape}")
        if changed is not None and refresh is None:
            refresh = changed
        return (
            self._render_one(0, colour, height, drill, gain, noise_sigma, changed, refresh),
            self._render_one(1, colour, height, drill, gain, noise_sigma, changed, refresh),
        )

    def surface_hits(
        self, cam: int, height: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray parameter t and grid coordinates of each pixel's hit with ``height`` (diagnostic)."""
        return self._hits(cam, height, (slice(None), slice(None)))

    # -- internals ------------------------------------------------------------------------------

    def _hits(
        self,
        cam: int,
        height: np.ndarray | None,
        win: tuple[slice, slice],
        start: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        iterations: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """t and grid coordinates of the hits of the pixels in the image window ``win``, by
        ``iterations`` fixed-point steps from ``start`` (t, grid x, y; the base surface's hits)."""
        c = self.cams[cam]
        t, gx, gy = c.t0[win], c.gx0[win], c.gy0[win]
        if height is None:
            return t, gx, gy
        if start is not None:
            t, gx, gy = start
        bx, by, inv_dz = c.bx[win], c.by[win], c.inv_dz[win]
        for _ in range(self.height_iterations if iterations is None else iterations):
            hz = cv2.remap(height, gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            t = cv2.multiply(cv2.subtract(hz, float(c.cz)), inv_dz)
            # cv2 arithmetic: threaded and about 3x faster than numpy temporaries at this size.
            gx = cv2.add(cv2.multiply(t, bx), float(c.ax))
            gy = cv2.add(cv2.multiply(t, by), float(c.ay))
        return t, gx, gy

    def _window_for(self, cam: int, changed: tuple[slice, slice] | None) -> tuple[slice, slice]:
        """The image window of the pixels whose surface can lie in the grid region ``changed``
        (to within a block of WINDOW_BLOCK_PX pixels)."""
        if changed is None:
            return EMPTY_WINDOW
        rows, cols = self.grid.shape
        r0, r1, _ = changed[0].indices(rows)
        c0, c1, _ = changed[1].indices(cols)
        if r1 <= r0 or c1 <= c0:
            return EMPTY_WINDOW
        key = (cam, r0, r1, c0, c1)
        win = self._windows.get(key)
        if win is None:
            m = 1.0 / self.grid.res_mm  # 1 mm: far more than any ray moves for a height change
            x_lo, x_hi, y_lo, y_hi = self._block_extents(cam)
            inside = (x_hi > c0 - m) & (x_lo < c1 + m) & (y_hi > r0 - m) & (y_lo < r1 + m)
            ys, xs = np.nonzero(inside)
            if ys.size == 0:
                win = EMPTY_WINDOW
            else:
                b = WINDOW_BLOCK_PX
                h, w = self.cams[cam].gx0.shape
                win = (
                    slice(int(ys.min()) * b, min((int(ys.max()) + 1) * b, h)),
                    slice(int(xs.min()) * b, min((int(xs.max()) + 1) * b, w)),
                )
            if len(self._windows) > 512:  # the scene's changed regions vary from frame to frame
                self._windows.clear()
            self._windows[key] = win
        return win

    def _block_extents(self, cam: int) -> tuple[np.ndarray, ...]:
        """Per block of pixels, the range of grid columns and rows the base surface's hits fall
        in: min x, max x, min y, max y (made once per camera)."""
        ext = self._blocks.get(cam)
        if ext is None:
            c = self.cams[cam]
            b = WINDOW_BLOCK_PX
            h, w = c.gx0.shape
            pad = ((0, -h % b), (0, -w % b))
            gx = np.pad(c.gx0, pad, mode="edge").reshape((h + pad[0][1]) // b, b, -1, b)
            gy = np.pad(c.gy0, pad, mode="edge").reshape((h + pad[0][1]) // b, b, -1, b)
            ext = (
                gx.min(axis=(1, 3)),
                gx.max(axis=(1, 3)),
                gy.min(axis=(1, 3)),
                gy.max(axis=(1, 3)),
            )
            self._blocks[cam] = ext
        return ext

    def _render_one(
        self,
        cam: int,
        colour: np.ndarray,
        height: np.ndarray | None,
        drill: DrillBit | None,
        gain: float,
        noise_sigma: float,
        changed: tuple[slice, slice] | None,
        refresh: tuple[slice, slice] | None,
    ) -> np.ndarray:
        if changed is None or cam not in self._last:
            t, gx, gy = self._hits(cam, height, (slice(None), slice(None)))
            img = cv2.remap(colour, gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            self._last[cam] = (img.copy(), gain, noise_sigma)
            self._scene[cam] = (img.copy(), t.copy(), gx.copy(), gy.copy())
            self._last_out.pop(cam, None)
            self._pending.pop(cam, None)
            if drill is not None:
                for box in (self._shadow_box(cam, drill, height), self._drill_box(cam, drill)):
                    if box is not None:
                        self._draw_bit(cam, img, t, box, drill, (0, 0))
            return self._post_process(img, gain, noise_sigma)
        raw, t_map, traced = self._trace_changed(cam, colour, height, changed)
        boxes: list[Box | None] = []
        for win, kind in ((traced, "window"), (self._window_for(cam, refresh), "refresh")):
            if win[0].stop > win[0].start and win[1].stop > win[1].start:
                boxes.append((win[1].start, win[1].stop, win[0].start, win[0].stop, kind))
        if drill is not None:
            boxes += [self._shadow_box(cam, drill, height), self._drill_box(cam, drill)]
        drawn = [b for b in boxes if b is not None]
        out = self._reference_out(cam).copy()
        if not drawn:
            return out
        # Only the bounding box of what changed (plus the blur's reach) is assembled from the
        # scene, redrawn and post-processed anew; the rest is the full render's image.
        h, w = raw.shape[:2]
        m = math.ceil(4 * self.blur_sigma_px) + 1 if self.blur_sigma_px > 0 else 0
        x0, y0 = min(b[0] for b in drawn), min(b[2] for b in drawn)
        x1, y1 = max(b[1] for b in drawn), max(b[3] for b in drawn)
        ex0, ey0, ex1, ey1 = max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, w), min(y1 + m, h)
        img = raw[ey0:ey1, ex0:ex1].copy()
        t = t_map[ey0:ey1, ex0:ex1]
        for b in drawn:
            if b[4] in ("shadow", "drill"):
                self._draw_bit(cam, img, t, b, drill, (ex0, ey0))  # type: ignore[arg-type]
        sub = self._post_process(img, gain, noise_sigma)
        out[y0:y1, x0:x1] = sub[y0 - ey0 : y1 - ey0, x0 - ex0 : x1 - ex0]
        return out

    def _trace_changed(
        self,
        cam: int,
        colour: np.ndarray,
        height: np.ndarray | None,
        changed: tuple[slice, slice],
    ) -> tuple[np.ndarray, np.ndarray, tuple[slice, slice]]:
        """Bring the camera's scene (raw image, hits) up to date where the grid region
        ``changed`` and the pixels still converging can be seen; returns its raw image, t and
        the image window traced."""
        raw, t_map, gx_map, gy_map = self._scene[cam]
        fresh = self._window_for(cam, changed)
        pending = self._pending.pop(cam, [])
        win = union_regions([fresh] + [w for w, _ in pending])
        if win is None:
            return raw, t_map, EMPTY_WINDOW
        t, gx, gy = t_map[win], gx_map[win], gy_map[win]
        still_moving = False
        for _ in range(max(self.height_iterations, 1) if height is not None else 1):
            t_new, gx, gy = self._hits(cam, height, win, start=(t, gx, gy), iterations=1)
            step = cv2.absdiff(t_new, t)
            t = t_new
            # A few pixels on a groove wall may never settle; the window's bulk decides.
            few = MOVING_SHARE * step.size
            still_moving = np.count_nonzero(step > CONVERGED_MM) > few
            if np.count_nonzero(step > STEP_AGAIN_MM) <= few:
                break
        if still_moving and height is not None:
            # Each window counts its own frames down, so a change in every frame (a groove
            # being cut) does not keep an old, larger window (a sinking egg's) traced for ever.
            catching_up = [(w, n - 1) for w, n in pending if n > 1]
            if fresh[0].stop > fresh[0].start:
                catching_up.append((fresh, CATCH_UP_FRAMES))
            if catching_up:
                self._pending[cam] = catching_up
        t_map[win], gx_map[win], gy_map[win] = t, gx, gy
        raw[win] = cv2.remap(colour, gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return raw, t_map, win

    def _reference_out(self, cam: int) -> np.ndarray:
        """The last full render, post-processed (with its own gain and noise), made once."""
        out = self._last_out.get(cam)
        if out is None:
            img0, gain0, noise0 = self._last[cam]
            out = self._post_process(img0.copy(), gain0, noise0)
            self._last_out[cam] = out
        return out

    def _post_process(self, img: np.ndarray, gain: float, noise_sigma: float) -> np.ndarray:
        """Lighting gain, optics blur and sensor noise."""
        if gain != 1.0:
            img = cv2.convertScaleAbs(img, alpha=gain)
        if self.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), self.blur_sigma_px)
        if noise_sigma > 0:
            img = self._add_noise(img, noise_sigma)
        return img

    def _add_noise(self, img: np.ndarray, sigma: float) -> np.ndarray:
        """Sensor noise from a window of a seeded bank: fresh noise per frame without drawing
        1.5 M normals. The bank holds the positive and negative parts as uint8, so adding it is
        two saturating uint8 operations."""
        bank = self._noise.get(sigma)
        pad = 64
        h, w = img.shape[0], img.shape[1]
        if bank is None:
            full_h, full_w = self.calib.image_size[1], self.calib.image_size[0]
            draw = np.rint(
                self.rng.standard_normal((3, full_h + pad, full_w + pad, 3), dtype=np.float32)
                * sigma
            )
            draw = np.clip(draw, -255, 255)
            bank = np.stack([np.maximum(draw, 0), np.maximum(-draw, 0)]).astype(np.uint8)
            self._noise[sigma] = bank
        k = int(self.rng.integers(bank.shape[1]))
        oy, ox = (int(v) for v in self.rng.integers(0, pad, size=2))
        win = (k, slice(oy, oy + h), slice(ox, ox + w))
        return cv2.subtract(cv2.add(img, bank[0][win]), bank[1][win])

    def _bbox(self, cam: int, pts: np.ndarray, pad: int, kind: str) -> Box | None:
        """The image box (x0, x1, y0, y1, kind) around the projections of ``pts``."""
        px = self.calib.project(cam, pts)
        w, h = self.calib.image_size
        x0 = max(math.floor(px[:, 0].min()) - pad, 0)
        x1 = min(math.ceil(px[:, 0].max()) + pad + 1, w)
        y0 = max(math.floor(px[:, 1].min()) - pad, 0)
        y1 = min(math.ceil(px[:, 1].max()) + pad + 1, h)
        if x0 >= x1 or y0 >= y1:
            return None
        return x0, x1, y0, y1, kind

    def _draw_bit(
        self,
        cam: int,
        img: np.ndarray,
        t_surf: np.ndarray,
        box: Box,
        drill: DrillBit,
        origin: tuple[int, int],
    ) -> None:
        """Draw what ``box`` is for, the bit's shadow or the bit itself. ``img`` and ``t_surf``
        are the part of the image whose top-left pixel is ``origin`` (x, y)."""
        draw = self._draw_shadow if box[4] == "shadow" else self._draw_drill
        draw(cam, img, t_surf, box, drill, origin)

    def _drill_box(self, cam: int, drill: DrillBit) -> Box | None:
        tx, ty, tz = drill.tip_mm
        r = drill.radius_mm
        a = np.linspace(0, 2 * math.pi, 9)
        ring = np.column_stack([tx + r * np.cos(a), ty + r * np.sin(a)])
        pts = np.concatenate(
            [
                np.column_stack([ring, np.full(len(ring), tz)]),
                np.column_stack([ring, np.full(len(ring), tz + drill.length_mm)]),
            ]
        )
        return self._bbox(cam, pts, 4, "drill")

    def _draw_drill(
        self,
        cam: int,
        img: np.ndarray,
        t_surf: np.ndarray,
        box: Box,
        drill: DrillBit,
        origin: tuple[int, int],
    ) -> None:
        """Draw the bit in ``box`` where it hides the surface (see _draw_bit)."""
        tx, ty, tz = drill.tip_mm
        r = drill.radius_mm
        x0, x1, y0, y1, _ = box
        c = self.cams[cam]
        d = c.dirs[y0:y1, x0:x1].astype(np.float64)
        o = c.origin
        # |o_xy + t d_xy - a_xy|^2 = r^2: the first root is where the ray enters the cylinder.
        wx, wy = o[0] - tx, o[1] - ty
        qa = d[..., 0] ** 2 + d[..., 1] ** 2
        qb = 2.0 * (wx * d[..., 0] + wy * d[..., 1])
        qc = wx * wx + wy * wy - r * r
        disc = qb * qb - 4.0 * qa * qc
        hit = disc > 0
        sq = np.sqrt(np.where(hit, disc, 0.0))
        t_in = (-qb - sq) / (2.0 * qa)
        t_out = (-qb + sq) / (2.0 * qa)
        z_in = o[2] + t_in * d[..., 2]
        z_out = o[2] + t_out * d[..., 2]
        top, bottom = tz + drill.length_mm, tz
        # The ray (going down) meets the side between tip and top, or enters through the top.
        side = hit & (z_in <= top) & (z_in >= bottom)
        through_top = hit & (z_in > top) & (z_out <= top)
        t_hit = np.where(side, t_in, (top - o[2]) / d[..., 2])
        ox, oy = origin
        local = (slice(y0 - oy, y1 - oy), slice(x0 - ox, x1 - ox))
        occl = (side | through_top) & (t_hit < t_surf[local])
        if not occl.any():
            return
        # Steel: shading from the surface normal, flutes as a helical stripe for some texture.
        p = o + t_hit[..., None] * d
        nx, ny = (p[..., 0] - tx) / r, (p[..., 1] - ty) / r
        lam = np.clip(nx * self.light[0] + ny * self.light[1], 0.0, 1.0) + 0.15
        ang = np.arctan2(ny, nx)
        flute = 0.75 + 0.25 * np.cos(3.0 * ang + (p[..., 2] - tz) * 8.0)
        grey = np.clip(150.0 * lam * flute + 35.0, 0, 255)
        patch = img[local]
        val = np.stack([grey * 1.02, grey, grey * 0.97], axis=-1)
        patch[occl] = np.clip(val[occl], 0, 255).astype(np.uint8)

    def _shadow_box(self, cam: int, drill: DrillBit, height: np.ndarray | None) -> Box | None:
        tx, ty, tz = drill.tip_mm
        r = drill.radius_mm
        lx, ly, lz = (float(v) for v in self.light)
        if lx * lx + ly * ly < 1e-12:
            return None
        top = tz + drill.length_mm
        hmap = self.base if height is None else height
        g = self.grid
        i = min(max(round((ty - g.y0_mm) / g.res_mm), 0), g.shape[0] - 1)
        j = min(max(round((tx - g.x0_mm) / g.res_mm), 0), g.shape[1] - 1)
        zs = float(hmap[i, j])  # the surface under the tip, for the shadow's bounding box
        # Where on the surface (near height zs) the axis' shadow falls, for the bounding box.
        s_near = (tz - zs - 1.0) / lz
        s_far = (top - zs + 1.0) / lz
        ends = []
        for s in (s_near, s_far):
            for ox, oy in ((r, 0), (-r, 0), (0, r), (0, -r)):
                ends.append([tx - s * lx + ox, ty - s * ly + oy, zs])
        return self._bbox(cam, np.array(ends), 6, "shadow")

    def _shadow_coeffs(self, cam: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per pixel, for the shadow test: d x l and d . l in the plane, and d_z (float32)."""
        k = self._shadow_k.get(cam)
        if k is None:
            d = self.cams[cam].dirs
            lx, ly, _ = (float(v) for v in self.light)
            k = (
                (d[..., 0] * ly - d[..., 1] * lx).astype(np.float32),
                (d[..., 0] * lx + d[..., 1] * ly).astype(np.float32),
                np.ascontiguousarray(d[..., 2], np.float32),
            )
            self._shadow_k[cam] = k
        return k

    def _draw_shadow(
        self,
        cam: int,
        img: np.ndarray,
        t_surf: np.ndarray,
        box: Box,
        drill: DrillBit,
        origin: tuple[int, int],
    ) -> None:
        """Darken the surface in ``box`` where the bit shadows it (see _draw_bit).

        A surface point p is in shadow if the ray from it towards the light passes within r of
        the bit's axis between tip and top. With p = o + t d and w = axis - p in the plane, the
        distance is |w x l| / |l|_xy and the ray meets the axis' vertical at s = (w . l) / |l|_xy^2;
        both are affine in t with per-pixel coefficients (_shadow_coeffs).
        """
        tx, ty, tz = drill.tip_mm
        r = drill.radius_mm
        lx, ly, lz = (float(v) for v in self.light)
        lh2 = lx * lx + ly * ly
        top = tz + drill.length_mm
        x0, x1, y0, y1, _ = box
        ox, oy = origin
        local = (slice(y0 - oy, y1 - oy), slice(x0 - ox, x1 - ox))
        kc, kp, dz = (a[y0:y1, x0:x1] for a in self._shadow_coeffs(cam))
        o = self.cams[cam].origin
        ax, ay = tx - float(o[0]), ty - float(o[1])
        t = t_surf[local]
        cross = np.float32(ax * ly - ay * lx) - t * kc
        proj = np.float32(ax * lx + ay * ly) - t * kp
        z_star = np.float32(o[2]) + t * dz + proj * np.float32(lz / lh2)
        shadow = (
            (np.abs(cross) < np.float32(r * math.sqrt(lh2)))
            & (proj > 0)
            & (z_star >= tz)
            & (z_star <= top)
        )
        if not shadow.any():
            return
        patch = img[local]
        patch[shadow] = (patch[shadow].astype(np.float32) * self.shadow_gain).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# Ground truth (tests and scorer only; host_py never imports this module)
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# A simple drilled-shell scene (vision tests and benchmarks; the World has its own egg)
# ---------------------------------------------------------------------------------------------

GROOVE_BGR = (205, 200, 212)  # exposed membrane: pale, low saturation


@dataclass(frozen=True)
class GrooveScene:
    """A curved, tilted shell with the circular groove of the drilling path around the origin.

    Heights in mm on a ``TaskGrid``; the flap is the disc inside the groove. ``height`` gives a
    frame's surface: the flap pressed down by ``deflection_mm`` (optionally hinged: zero at the
    hinge side, twice the mean at the opposite edge), the whole egg shifted by ``shift_mm``.
    """

    radius_mm: float = 4.0
    groove_width_mm: float = 0.5
    groove_depth_mm: float = 0.3
    sphere_radius_mm: float = 25.0
    slope: tuple[float, float] = (0.06, -0.03)  # tilt of the shell, dz/dx and dz/dy

    def _r(self, grid: TaskGrid) -> np.ndarray:
        x, y = grid.coords()
        return np.hypot(x, y)

    def shell(self, grid: TaskGrid) -> np.ndarray:
        """The intact shell surface (before drilling)."""
        x, y = grid.coords()
        return (
            -(x**2 + y**2) / (2 * self.sphere_radius_mm) + self.slope[0] * x + self.slope[1] * y
        ).astype(np.float32)

    def groove(self, grid: TaskGrid) -> np.ndarray:
        """Groove depth profile (mm, >= 0): smooth walls, flat floor."""
        dist = np.abs(self._r(grid) - self.radius_mm)
        half = self.groove_width_mm / 2
        wall = 0.08
        prof = np.clip((half - dist) / wall, 0.0, 1.0)
        return (self.groove_depth_mm * prof).astype(np.float32)

    def flap(self, grid: TaskGrid) -> np.ndarray:
        return self._r(grid) < self.radius_mm

    def height(
        self,
        grid: TaskGrid,
        *,
        drilled: bool = True,
        deflection_mm: float = 0.0,
        hinge_deg: float | None = None,
        shift_mm: float = 0.0,
    ) -> np.ndarray:
        h = self.shell(grid)
        if drilled:
            h = h - self.groove(grid)
        if deflection_mm:
            if hinge_deg is None:
                push = np.full(grid.shape, deflection_mm, np.float32)
            else:
                x, y = grid.coords()
                a = math.radians(hinge_deg)
                # Hinge line tangent to the circle at angle a: zero there, 2x mean opposite.
                s = (self.radius_mm - (x * math.cos(a) + y * math.sin(a))) / self.radius_mm
                push = (deflection_mm * s).astype(np.float32)
            h = h - np.where(self.flap(grid), push, 0.0).astype(np.float32)
        return (h + shift_mm).astype(np.float32)

    def colour(self, grid: TaskGrid, seed: int = 0, *, drilled: bool = True) -> np.ndarray:
        tex = shell_texture(grid, seed)
        if not drilled:
            return tex
        g = self.groove(grid) / max(self.groove_depth_mm, 1e-9)
        w = cv2.GaussianBlur(g.astype(np.float32), (0, 0), 1.5)[..., None]
        groove = np.array(GROOVE_BGR, np.float32)[None, None, :]
        return np.clip(tex * (1 - w) + groove * w, 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# Calibration target (for `ards calibrate` tests and a simulated calibration session)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BoardPose:
    """A chessboard's pose in the task frame: rotation (degrees about x, y, z) and its centre."""

    rot_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    centre_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def rotation(self) -> np.ndarray:
        a, b, c = (math.radians(v) for v in self.rot_deg)
        return _rot("z", c) @ _rot("y", b) @ _rot("x", a)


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
