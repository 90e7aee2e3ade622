"""What the stereo cameras see of a specimen's surface, and whether the renderer can draw it.

The stereo renderer traces each pixel's ray to a height field on a task-frame grid by a fixed
point, t = (h(o + t d) - o_z) / d_z. Two things must hold for every pixel:

* the grid holds the hit (a strongly curved surface drops away from the window, so the rays at
  the image's edges meet it further out than they meet the plane z = 0, which is what
  ``TaskGrid.covering`` sizes the grid for);
* the fixed point converges: its step scales an error by k = (grad h . d_xy) / d_z, so the
  surface must not slope towards the grazing rays too steeply (|k| < MAX_CONTRACTION). Beyond
  that a ray grazes the surface or meets it more than once (the surface hides itself).

A surface curved like a mouse skull's (radii of 5-10 mm) drops away so fast that the rays at
the image's edges never meet its paraboloid at all (they stay above it); no specimen reaches
that far down anyway. The scene is the specimen down to CLIP_DEPTH_MM below the window and
the holder's floor beyond (``clipped``): a height field every ray meets. Eggs of the default
population lie above the floor everywhere in view (12 mm down at the image's corners at most),
so the floor changes nothing for them.

``scene_grid`` sizes the scene grid from the surface's actual extent in both cameras' views
(today's ``TaskGrid.covering`` grid when that already holds it, so an egg that rendered before
renders bit for bit as before). ``check_renderable`` refuses a world config up front, before a
trial is built, for the most curved and most tilted surface its population can draw, with a
``ConfigError`` naming the field and value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ards.config import ConfigError
from ards.vision.config import CROP_BEYOND_PATH_MM
from ards.vision.mscs_calibration import MscsCalibration

from sim_devices.rendering.mscs_rig import pixel_rays, simulated_calibration
from sim_devices.rendering.task_grid import TaskGrid

Surface = Callable[[np.ndarray, np.ndarray], np.ndarray]

# Below this depth under the window the cameras see the holder's floor, not the specimen.
CLIP_DEPTH_MM = 15.0
# |k| of the fixed point anywhere in view: at 0.8, 60 steps shrink an error 1e-6 fold.
MAX_CONTRACTION = 0.8
FIXED_POINT_STEPS = 60
# Per-frame height maps differ from the base surface (groove, flap, sinking on the clamp) by
# well under 2 mm; a ray moves sideways by |dz| |d_xy| / |d_z| < 0.3 mm for that. The grid
# holds every base hit with this much to spare.
HIT_PAD_MM = 0.5
# A larger scene would take more memory than a render process should (height, colour and the
# scene's copies: ~20 bytes a cell).
MAX_GRID_CELLS = 16_000_000
# The stereo crop's half side beyond the path radius (the detector's, ards.vision.config.for_radius)
# and the square rendered anew each frame beyond the crop (the detector's window padding).
CROP_MARGIN_MM = CROP_BEYOND_PATH_MM
ANIMATE_MARGIN_MM = 0.5


@dataclass(frozen=True)
class ViewExtent:
    """Where the base surface's hits of one or both cameras fall: the task-frame box, the
    largest |k| of the fixed point there and whether every ray converged."""

    lo_mm: tuple[float, float]
    hi_mm: tuple[float, float]
    contraction: float
    converged: bool
    worst_xy_mm: tuple[float, float]  # where |k| is largest


def clipped(surface: Surface) -> Surface:
    """``surface`` down to CLIP_DEPTH_MM below the window, the holder's floor beyond."""

    def z(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.maximum(surface(x, y), -CLIP_DEPTH_MM)

    return z


def _probe_pixels(calib: MscsCalibration, step: int = 32) -> np.ndarray:
    """The image border (every other pixel) and an interior lattice (every ``step`` pixels)."""
    w, h = calib.image_size
    xs = np.arange(0, w, 2, dtype=np.float64)
    ys = np.arange(0, h, 2, dtype=np.float64)
    w, h = len(xs), len(ys)
    xs[-1], ys[-1] = calib.image_size[0] - 1, calib.image_size[1] - 1
    border = [
        np.column_stack([xs, np.zeros(w)]),
        np.column_stack([xs, np.full(w, ys[-1])]),
        np.column_stack([np.zeros(h), ys]),
        np.column_stack([np.full(h, xs[-1]), ys]),
    ]
    gu, gv = np.meshgrid(np.arange(0, xs[-1], step), np.arange(0, ys[-1], step))
    return np.concatenate([*border, np.column_stack([gu.ravel(), gv.ravel()])])


def _gradient(surface: Surface, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = 1e-4
    gx = (surface(x + e, y) - surface(x - e, y)) / (2 * e)
    gy = (surface(x, y + e) - surface(x, y - e)) / (2 * e)
    return np.asarray(gx), np.asarray(gy)


def view_extent(calib: MscsCalibration, surface: Surface) -> ViewExtent:
    """Both cameras' hits with ``surface`` (z = surface(x, y), mm, vectorised) over the image."""
    pixels = _probe_pixels(calib)
    boxes, worst_k, worst_xy, converged = [], 0.0, (0.0, 0.0), True
    for cam in (0, 1):
        o, d = pixel_rays(calib, cam, pixels)
        t = -o[2] / d[:, 2]
        done = False
        for _ in range(FIXED_POINT_STEPS):
            x, y = o[0] + t * d[:, 0], o[1] + t * d[:, 1]
            t_new = (np.asarray(surface(x, y)) - o[2]) / d[:, 2]
            done = bool(np.all(np.isfinite(t_new))) and float(np.max(np.abs(t_new - t))) < 1e-6
            t = t_new
            if done or not np.all(np.isfinite(t)):
                break
        converged &= done
        x, y = o[0] + t * d[:, 0], o[1] + t * d[:, 1]
        if not np.all(np.isfinite(x + y)):
            return ViewExtent((0, 0), (0, 0), math.inf, False, (0.0, 0.0))
        gx, gy = _gradient(surface, x, y)
        k = np.abs((gx * d[:, 0] + gy * d[:, 1]) / d[:, 2])
        i = int(np.argmax(k))
        if k[i] > worst_k:
            worst_k, worst_xy = float(k[i]), (float(x[i]), float(y[i]))
        boxes.append((x.min(), y.min(), x.max(), y.max()))
    b = np.array(boxes)
    return ViewExtent(
        (float(b[:, 0].min()), float(b[:, 1].min())),
        (float(b[:, 2].max()), float(b[:, 3].max())),
        worst_k,
        converged,
        worst_xy,
    )


def _holds(grid: TaskGrid, ext: ViewExtent, pad_mm: float) -> bool:
    rows, cols = grid.shape
    x1 = grid.x0_mm + (cols - 1) * grid.res_mm
    y1 = grid.y0_mm + (rows - 1) * grid.res_mm
    return (
        ext.lo_mm[0] - pad_mm >= grid.x0_mm
        and ext.lo_mm[1] - pad_mm >= grid.y0_mm
        and ext.hi_mm[0] + pad_mm <= x1
        and ext.hi_mm[1] + pad_mm <= y1
    )


def renderable_problem(ext: ViewExtent, cells: int) -> str | None:
    """Why a surface with this view cannot be rendered (None: it can)."""
    if not ext.converged or ext.contraction >= MAX_CONTRACTION:
        x, y = ext.worst_xy_mm
        return (
            f"the surface slopes too steeply for the stereo cameras' rays near ({x:.1f}, "
            f"{y:.1f}) mm in view (ray-tracing step factor {ext.contraction:.2f}, the renderer "
            f"needs < {MAX_CONTRACTION}): the rays graze it there"
        )
    if cells > MAX_GRID_CELLS:
        return (
            f"the stereo cameras see {ext.hi_mm[0] - ext.lo_mm[0]:.0f} x "
            f"{ext.hi_mm[1] - ext.lo_mm[1]:.0f} mm of the surface ({cells} grid cells, the "
            f"renderer holds at most {MAX_GRID_CELLS})"
        )
    return None


def scene_grid(
    calib: MscsCalibration, surface: Surface, res_mm: float = 0.02, where: str = "the surface"
) -> TaskGrid:
    """The scene grid for ``surface`` (as ``clipped`` draws it): ``TaskGrid.covering(calib)`` if
    it holds both cameras' view of the surface (plus HIT_PAD_MM), else a grid sized from that
    view. ValueError (naming
    ``where``) if the surface cannot be rendered at all."""
    grid = TaskGrid.covering(calib, res_mm)
    ext = view_extent(calib, clipped(surface))
    if _holds(grid, ext, HIT_PAD_MM):
        problem = renderable_problem(ext, grid.shape[0] * grid.shape[1])
    else:
        x0 = min(grid.x0_mm, ext.lo_mm[0] - 2 * HIT_PAD_MM)
        y0 = min(grid.y0_mm, ext.lo_mm[1] - 2 * HIT_PAD_MM)
        x1 = max(grid.x0_mm + (grid.shape[1] - 1) * res_mm, ext.hi_mm[0] + 2 * HIT_PAD_MM)
        y1 = max(grid.y0_mm + (grid.shape[0] - 1) * res_mm, ext.hi_mm[1] + 2 * HIT_PAD_MM)
        shape = (math.ceil((y1 - y0) / res_mm) + 1, math.ceil((x1 - x0) / res_mm) + 1)
        problem = renderable_problem(ext, shape[0] * shape[1])
        grid = TaskGrid(float(x0), float(y0), res_mm, shape)
    if problem:
        raise ValueError(f"{where}: {problem}")
    return grid


def paraboloid(
    radius_minor_mm: float, radius_major_mm: float, axis_rad: float, slope: tuple[float, float]
) -> Surface:
    """The population's surface shape (``physics.egg.EggGeometry.surface_z`` without its
    offset): a tilted elliptic paraboloid."""
    c, s = math.cos(axis_rad), math.sin(axis_rad)
    qxx = c * c / radius_minor_mm + s * s / radius_major_mm
    qyy = s * s / radius_minor_mm + c * c / radius_major_mm
    qxy = c * s * (1 / radius_minor_mm - 1 / radius_major_mm)

    def z(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return slope[0] * x + slope[1] * y - 0.5 * (qxx * x * x + 2 * qxy * x * y + qyy * y * y)

    return z


def _worst_problem(
    r_minor: float, r_major: float, tilt_deg: float, calib: MscsCalibration, crop_half_mm: float
) -> str | None:
    """The first problem of the surfaces with these radii and tilt, over the axis and tilt
    directions (the cameras' baseline makes the view asymmetric): the rays, the grid, and the
    detector's crop square (half side ``crop_half_mm``) on the specimen, above the floor."""
    tilt = math.tan(math.radians(tilt_deg))
    c = crop_half_mm
    corners = np.array([-c, c, -c, c]), np.array([-c, -c, c, c])
    for axis_deg in (0.0, 45.0, 90.0, 135.0):
        for dir_deg in range(0, 360, 45) if tilt > 0 else (0,):
            a = math.radians(dir_deg)
            surf = paraboloid(
                r_minor, r_major, math.radians(axis_deg), (tilt * math.cos(a), tilt * math.sin(a))
            )
            deepest = -float(np.min(surf(*corners)))
            if deepest >= CLIP_DEPTH_MM:
                return (
                    f"the detector's crop ({c:.1f} mm half side) reaches {deepest:.1f} mm below "
                    f"the window, past the specimen's {CLIP_DEPTH_MM:.0f} mm the cameras render"
                )
            grid = TaskGrid.covering(calib)
            ext = view_extent(calib, clipped(surf))
            cells = grid.shape[0] * grid.shape[1]
            if not _holds(grid, ext, HIT_PAD_MM):
                w = ext.hi_mm[0] - ext.lo_mm[0] + 4 * HIT_PAD_MM
                h = ext.hi_mm[1] - ext.lo_mm[1] + 4 * HIT_PAD_MM
                cells = max(cells, math.ceil(w / grid.res_mm) * math.ceil(h / grid.res_mm))
            problem = renderable_problem(ext, cells)
            if problem:
                return problem
    return None


def check_renderable(config: object, calib: MscsCalibration | None = None) -> None:
    """Refuse a ``WorldConfig`` whose specimens the cameras cannot render (ConfigError naming
    the field and value): the most curved surface its population draws (both radii at their
    lower bounds), flat and at its steepest tilt; and a path radius whose stereo crop leaves
    the stereo field. Cheap (a few ms): run it where a world or trial is built."""
    calib = calib or simulated_calibration()
    eggs = config.eggs  # type: ignore[attr-defined]
    spec = config.specimen  # type: ignore[attr-defined]
    r1 = float(min(eggs.curvature_radius_minor_mm))
    r2 = float(min(eggs.curvature_radius_major_mm))
    if r1 <= 0 or r2 <= 0:
        field = "curvature_radius_minor_mm" if r1 <= 0 else "curvature_radius_major_mm"
        value = getattr(eggs, field)
        raise ConfigError(f"eggs.{field} = {tuple(value)!r}: radii must be > 0")
    tilt = float(max(eggs.tilt_deg))
    half = float(spec.path_radius_mm) + CROP_MARGIN_MM + ANIMATE_MARGIN_MM
    problem = _worst_problem(r1, r2, 0.0, calib, half)
    if problem:
        field = "curvature_radius_minor_mm" if r1 <= r2 else "curvature_radius_major_mm"
        value = getattr(eggs, field)
        raise ConfigError(f"eggs.{field} = {tuple(value)!r}: {problem}")
    problem = _worst_problem(r1, r2, tilt, calib, half)
    if problem:
        raise ConfigError(f"eggs.tilt_deg = {tuple(eggs.tilt_deg)!r}: {problem}")
    # The detector's crop (and the square rendered anew) must lie inside both cameras' view of
    # the plane at the window.
    r = float(spec.path_radius_mm)
    w, h = calib.image_size
    square = np.array(
        [[-half, -half, 0.0], [half, -half, 0.0], [-half, half, 0.0], [half, half, 0.0]]
    )
    for cam in (0, 1):
        px = calib.project(cam, square)
        if (
            px[:, 0].min() < 0
            or px[:, 1].min() < 0
            or px[:, 0].max() > w - 1
            or px[:, 1].max() > h - 1
        ):
            raise ConfigError(
                f"specimen.path_radius_mm = {r!r}: the stereo crop ({half:.1f} mm half side, "
                "the radius plus the detector's margins) leaves camera "
                f"{cam}'s field of view"
            )
