"""Camera sources on the simulated world, with the interface the rig's cameras have.

``StereoCameraSource.read()`` -> ``StereoFrame(utime, seq, left, right)`` (540 x 960 BGR each)
and ``OverviewCameraSource.read()`` -> ``OverviewFrame(utime, seq, image)`` (2160 x 3840 BGR).
``read()`` returns None until the next frame is due (20 Hz and 30 Hz by default), like a camera
that has not exposed a new frame yet. Under ``stereo_repeat`` the stereo camera sends its last
images again under a new seq and utime. Under the ``camera_freeze`` fault both return their last
frame again (same seq and utime), as a stalled driver does.

Both read the world only through its frozen state (``world.state()``, sim_devices.state). The
stereo scene is built on the MSCS renderer's task grid (sim_devices.rendering.stereo): height =
the egg's outer surface - groove depth - flap deflection (inside the path) - the bending of the
bone around it (a skull's surround, fading out at its reach) - the egg's sinking on its clamp;
colour = a shell texture whose groove turns from chalky white (cut bone) to grey membrane with
depth (low saturation, which the detector's HSV segmentation keys on), darker where ligaments
have fractured. Only the region around the window is recomputed, and the colour only when the
groove changed visibly; the scene reports the grid region that changed since the last frame
(the flap when it moved, the groove cells a cut deepened, everything when the egg sank on its
clamp), and only the pixels that see it are ray traced anew. Lighting gain: a seeded
random walk within +-6 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from ards.config import ConfigError

from sim_devices.params import RING_BINS
from sim_devices.rendering.coverage import ANIMATE_MARGIN_MM as ANIMATE_MARGIN_BEYOND_CROP_MM
from sim_devices.rendering.coverage import CROP_MARGIN_MM, clipped, scene_grid
from sim_devices.rendering.drill import DrillBit
from sim_devices.rendering.mscs_rig import simulated_calibration
from sim_devices.rendering.overview_look import EggSurface
from sim_devices.rendering.overview_renderer import OverviewRenderer
from sim_devices.rendering.stereo import StereoRenderer, union_regions
from sim_devices.rendering.textures import bone_texture, shell_texture
from sim_devices.state import GrooveState, WorldView

GROOVE_SHALLOW_BGR = np.array([205.0, 208.0, 212.0], np.float32)  # cut bone, chalky
GROOVE_DEEP_BGR = np.array([138.0, 132.0, 150.0], np.float32)  # membrane through thin bone
# Bone: the dura shows pink-red through the thinning floor (hue outside the detector's shell
# band, so the cut is never taken for the surface).
GROOVE_DEEP_BONE_BGR = np.array([128.0, 112.0, 176.0], np.float32)
# The region recomputed per frame reaches this far past the path (4.8 mm at r = 4 mm): the
# groove's outer half and its walls.
ROI_MARGIN_MM = 0.8
# The square rendered anew per frame: the detector's crop (r + 1.5 mm half side,
# ards.vision.config.for_radius) plus its window padding (0.4 mm), 6.0 mm at
# r = 4 mm; the renderer redraws the pixels seeing 1 mm around it, which covers SGBM's
# disparity range (+-1 mm) too.
ANIMATE_MARGIN_MM = CROP_MARGIN_MM + ANIMATE_MARGIN_BEYOND_CROP_MM
AUTO = "auto"
# The egg's sinking on its clamp, and the flap's pose, are redrawn when some point of them moved
# by this much since they were last drawn: the renderer's own tolerance (mscs.CONVERGED_MM), and
# a twentieth of the detector's 0.02 mm accuracy. A whole-egg shift moves the flap and the shell
# around it alike, so it never shows as deflection, but redrawing it retraces every pixel; the
# drill's thrust flexes the flap by less than this through most of a drilling pass.
MOVE_STEP_MM = 1e-3


@dataclass
class StereoFrame:
    utime: int
    seq: int
    left: np.ndarray
    right: np.ndarray


@dataclass
class OverviewFrame:
    utime: int
    seq: int
    image: np.ndarray


class _Pacing:
    def __init__(self, world: WorldView, fps: float) -> None:
        self.world = world
        self.period = 1.0 / fps
        self.next_t = -math.inf
        self.seq = 0
        self.last: Any = None

    def due(self) -> bool:
        w = self.world
        if self.last is not None and w.faults.active("camera_freeze", w.t):
            return False
        return w.t + 1e-9 >= self.next_t

    def frozen(self) -> bool:
        return self.last is not None and self.world.faults.active("camera_freeze", self.world.t)

    def stamp(self) -> tuple[int, int]:
        w = self.world
        self.next_t = w.t + self.period if self.next_t == -math.inf else self.next_t + self.period
        self.next_t = max(self.next_t, w.t + 0.5 * self.period)
        self.seq += 1
        return int(w.t * 1e6), self.seq


def _box(rows: np.ndarray, cols: np.ndarray) -> tuple[slice, slice]:
    """The grid region holding the cells (rows, cols); empty for no cells."""
    if rows.size == 0:
        return (slice(0, 0), slice(0, 0))
    return (
        slice(int(rows.min()), int(rows.max()) + 1),
        slice(int(cols.min()), int(cols.max()) + 1),
    )


def _clip(region: tuple[slice, slice] | None, to: tuple[slice, slice]) -> tuple[slice, slice]:
    """``region`` (None: nothing) cut to the grid region ``to`` (whose bounds are set)."""
    if region is None:
        return (slice(0, 0), slice(0, 0))
    r0 = to[0].start if region[0].start is None else max(region[0].start, to[0].start)
    r1 = to[0].stop if region[0].stop is None else min(region[0].stop, to[0].stop)
    c0 = to[1].start if region[1].start is None else max(region[1].start, to[1].start)
    c1 = to[1].stop if region[1].stop is None else min(region[1].stop, to[1].stop)
    return (slice(r0, max(r1, r0)), slice(c0, max(c1, c0)))


class StereoScene:
    """Height and colour maps of the world on the MSCS task grid, updated incrementally."""

    def __init__(self, world: WorldView, grid: Any, seed: int) -> None:
        self.world = world
        self.grid = grid
        x, y = grid.coords()
        state = world.state()
        geo = state.geometry
        # The specimen down to the holder's floor (coverage.clipped: the view of a strongly
        # curved surface; no egg of the default population reaches the floor).
        self.base_height = np.asarray(clipped(geo.surface_z)(x, y), np.float32)
        bone = world.config.specimen.look == "bone"
        self.base_colour = (bone_texture if bone else shell_texture)(grid, seed=seed)
        self.groove_deep_bgr = GROOVE_DEEP_BONE_BGR if bone else GROOVE_DEEP_BGR
        self.height = self.base_height.copy()
        self.colour = self.base_colour.copy()
        self._shift = 0.0
        g = state.groove
        # The region that changes: a box around the window.
        res = grid.res_mm
        # The groove lies at the physics' radius; the specimen's may differ only in a world
        # whose physics does not follow its profile yet: cover both.
        eggs = world.config.eggs
        # A surround that bends (the skull's) moves the bone out to its reach; a rigid one
        # (the egg's) leaves it where it was.
        self._reach_mm = eggs.surround_reach_mm if max(eggs.surround_n_mm) > 0 else 0.0
        roi_mm = max(float(g.r), world.config.specimen.path_radius_mm) + max(
            ROI_MARGIN_MM, self._reach_mm
        )
        c0 = max(int((-roi_mm - grid.x0_mm) / res), 0)
        c1 = min(int((roi_mm - grid.x0_mm) / res) + 2, grid.shape[1])
        r0 = max(int((-roi_mm - grid.y0_mm) / res), 0)
        r1 = min(int((roi_mm - grid.y0_mm) / res) + 2, grid.shape[0])
        self.roi = (slice(r0, r1), slice(c0, c1))
        rx = x[:, c0:c1]
        ry = y[r0:r1, :]
        rx, ry = np.broadcast_arrays(rx, ry)
        rr = np.hypot(rx, ry)
        self.inside = rr < g.r  # moves with the flap (the groove's inner half too)
        self._flap_reach_mm = float(g.r)  # how far a flap cell lies from the tilt axes, at most
        self.rx = rx[self.inside].astype(np.float32)
        self.ry = ry[self.inside].astype(np.float32)
        # The bent surround: the rim's displacement, falling to none at the reach (a cubic with
        # no slope at either end: the bone leaves the rim level and meets the rest smoothly).
        self.around = ~self.inside & (rr < g.r + self._reach_mm)
        t = np.clip((rr[self.around] - g.r) / max(self._reach_mm, 1e-9), 0.0, 1.0)
        self.around_w = (1.0 - 3.0 * t * t + 2.0 * t * t * t).astype(np.float32)
        self.ax = rx[self.around].astype(np.float32)
        self.ay = ry[self.around].astype(np.float32)
        rows, cols = np.nonzero(self.around)
        self.around_box = _box(rows + r0, cols + c0)
        self._surround_reach_total = float(g.r) + self._reach_mm
        u = rr - g.r
        band = np.abs(u) < g.u[-1] - 1e-6
        self.band = band
        theta = np.arctan2(ry, rx)[band] % (2 * math.pi)
        self.band_bin = np.minimum((theta / g.dtheta).astype(np.int64), RING_BINS - 1)
        pos = (u[band] - g.u[0]) / (g.u[1] - g.u[0])
        self.band_j = np.minimum(np.floor(pos).astype(np.int64), len(g.u) - 2)
        self.band_f = (pos - self.band_j).astype(np.float32)
        self.base_roi_h = self.base_height[self.roi].copy()
        self.base_roi_c = self.base_colour[self.roi].copy()
        rng = np.random.default_rng([seed, 0x6C0])
        grain = cv2.GaussianBlur(
            rng.standard_normal(self.base_roi_h.shape).astype(np.float32), (0, 0), 2.5
        )
        self.band_grain = 1.0 + 0.06 * grain[band] / (grain.std() + 1e-9)  # texture in the cut
        rows, cols = np.nonzero(band)
        self.band_rows, self.band_cols = rows + r0, cols + c0
        self.band_flat = np.ravel_multi_index((self.band_rows, self.band_cols), grid.shape)
        rows, cols = np.nonzero(self.inside)
        self.inside_box = _box(rows + r0, cols + c0)
        self.band_shell = self.base_colour.reshape(-1, 3)[self.band_flat].astype(np.float32)
        self._colour_floor: np.ndarray | None = None
        self._colour_structure = -1
        self._depth: tuple[int, np.ndarray] | None = None  # (groove version, band depth)
        self._q = np.zeros(3)
        self._p = np.zeros(3)
        # The grid region whose height or colour the last update changed (None: none of it),
        # and what changed since the camera last took it (take_changed).
        self.changed: tuple[slice, slice] | None = (slice(None), slice(None))
        self._untaken: tuple[slice, slice] | None = self.changed

    def _band_depth(self, g: GrooveState) -> np.ndarray:
        """The groove's depth at each band cell (float32), recomputed only when it changed."""
        if self._depth is None or self._depth[0] != g.version:
            d = g.depth
            i, j, f = self.band_bin, self.band_j, self.band_f
            self._depth = (g.version, (d[i, j] * (1 - f) + d[i, j + 1] * f).astype(np.float32))
        return self._depth[1]

    def update(self) -> tuple[np.ndarray, np.ndarray]:
        state = self.world.state()
        g = state.groove
        changed: list[tuple[slice, slice]] = []
        shift = state.pose.clamp_shift_mm
        if abs(shift - self._shift) > MOVE_STEP_MM:
            self._shift = shift
            cv2.subtract(self.base_height, float(shift), dst=self.height)
            changed.append((slice(None), slice(None)))  # the whole egg sank or rose
        last_depth = None if self._depth is None else self._depth[1]
        depth = self._band_depth(g)
        if depth is not last_depth:
            moved = np.flatnonzero(depth != last_depth) if last_depth is not None else slice(None)
            if last_depth is None or moved.size:
                changed.append(_box(self.band_rows[moved], self.band_cols[moved]))
        q = state.pose.flap_q
        dq = np.abs(np.asarray(q, dtype=float) - self._q)
        if dq[0] + (dq[1] + dq[2]) * self._flap_reach_mm > MOVE_STEP_MM:
            self._q = np.array(q, dtype=float)
            changed.append(self.inside_box)
        q = self._q  # the pose drawn
        if self._reach_mm > 0:
            p_now = state.pose.surround_q
            dp = np.abs(np.asarray(p_now, dtype=float) - self._p)
            if dp[0] + (dp[1] + dp[2]) * self._surround_reach_total > MOVE_STEP_MM:
                self._p = np.array(p_now, dtype=float)
                changed.append(self.around_box)
        p = self._p
        if changed or depth is not last_depth:  # else the height map is the last frame's
            roi_h = self.base_roi_h - np.float32(self._shift)
            roi_h[self.band] -= depth
            if abs(q[0]) + abs(q[1]) + abs(q[2]) > 0:
                roi_h[self.inside] -= (
                    np.float32(q[0]) + np.float32(q[1]) * self.rx + np.float32(q[2]) * self.ry
                )
            if abs(p[0]) + abs(p[1]) + abs(p[2]) > 0:
                roi_h[self.around] -= self.around_w * (
                    np.float32(p[0]) + np.float32(p[1]) * self.ax + np.float32(p[2]) * self.ay
                )
            self.height[self.roi] = roi_h
        if self._colour_floor is None or g.structure_version != self._colour_structure:
            bins = np.ones(RING_BINS, dtype=bool)
        else:
            bins = np.abs(g.floor - self._colour_floor) > 0.005
        if bins.any():
            self._colour_floor = np.where(
                bins, g.floor, self._colour_floor if self._colour_floor is not None else g.floor
            )
            self._colour_structure = g.structure_version
            changed.append(self._paint(g, depth, bins))
        self.changed = union_regions(changed)
        self._untaken = union_regions([self.changed, self._untaken])
        return self.height, self.colour

    def take_changed(self) -> tuple[slice, slice] | None:
        """The grid region changed since the last call (over any number of updates)."""
        region, self._untaken = self._untaken, None
        return region

    def _paint(self, g: GrooveState, depth: np.ndarray, bins: np.ndarray) -> tuple[slice, slice]:
        """Repaint the groove's cells in the bins that changed; returns the region painted."""
        sel = np.flatnonzero(bins[self.band_bin])
        b = self.band_bin[sel]
        d = depth[sel]
        frac = np.clip(d / g.thickness[b], 0.0, 1.0).astype(np.float32)[:, None]
        alpha = np.clip(d / 0.02, 0.0, 1.0).astype(np.float32)[:, None]  # visible from 20 um
        tone = GROOVE_SHALLOW_BGR * (1 - frac) + self.groove_deep_bgr * frac
        tone *= self.band_grain[sel, None]
        tone[g.fractured[b]] *= 0.8  # a hairline crack darkens the cut
        out = self.band_shell[sel] * (1 - alpha) + tone * alpha
        self.colour.reshape(-1, 3)[self.band_flat[sel]] = np.clip(out, 0, 255).astype(np.uint8)
        return _box(self.band_rows[sel], self.band_cols[sel])


class StereoCameraSource:
    """The simulated MSCS pair: renders the world through ``sim_devices.rendering.stereo``."""

    def __init__(
        self,
        world: WorldView,
        *,
        fps: float = 20.0,
        calibration: Any = None,
        grid: Any = None,
        seed: int | None = None,
        noise_sigma: float | None = None,
        animate_half_mm: float | str | None = AUTO,
    ) -> None:
        """``animate_half_mm``: after the first frame, only the pixels that see the square of this
        half side around the window are rendered anew (the renderer's changed-region path: ray
        traced where the scene changed, fresh lighting and noise over the whole square); the
        rest of the image keeps the first frame's pixels. The Deflection Detector reads only its
        crop (r + 1.5 mm half side by default, plus the disparity margin), so this saves ~3/4 of
        the render without changing what it sees. "auto": the path radius plus
        ANIMATE_MARGIN_MM (6.0 mm at r = 4 mm); None renders every pixel of every frame; a rig
        whose detector crop is larger must raise it.

        ``grid``: the scene grid, by default sized from the surface's view
        (``coverage.scene_grid``); a surface the renderer cannot draw raises ConfigError."""
        self.world = world
        self.calibration = calibration or simulated_calibration()
        self.grid = grid or self._scene_grid(world)
        seed = world.seed if seed is None else seed
        self.scene = StereoScene(world, self.grid, seed)
        self.renderer = StereoRenderer(
            self.calibration, self.grid, self.scene.base_height, seed=seed
        )
        self._animate: tuple[slice, slice] | None = None
        self._rendered_once = False
        if animate_half_mm == AUTO:
            animate_half_mm = world.config.specimen.path_radius_mm + ANIMATE_MARGIN_MM
        if animate_half_mm is not None:
            animate_half_mm = float(animate_half_mm)
            g = self.grid
            c0 = max(int((-animate_half_mm - g.x0_mm) / g.res_mm), 0)
            c1 = min(int((animate_half_mm - g.x0_mm) / g.res_mm) + 2, g.shape[1])
            r0 = max(int((-animate_half_mm - g.y0_mm) / g.res_mm), 0)
            r1 = min(int((animate_half_mm - g.y0_mm) / g.res_mm) + 2, g.shape[0])
            self._animate = (slice(r0, r1), slice(c0, c1))
        cam = world.config.camera
        self.noise_sigma = cam.stereo_noise_sd if noise_sigma is None else noise_sigma
        self._rng = np.random.default_rng([seed, 0x57E])
        self._gain = 1.0
        self._pace = _Pacing(world, fps)
        self.drill_radius_mm = world.config.drill.burr_radius_mm

    def _scene_grid(self, world: WorldView) -> Any:
        geo = world.state().geometry
        try:
            return scene_grid(self.calibration, geo.surface_z)
        except ValueError as exc:
            p = geo.params
            raise ConfigError(
                f"eggs: this world's specimen (seed {world.seed}: curvature radii "
                f"{p.radius_minor_mm:.1f} and {p.radius_major_mm:.1f} mm, slope "
                f"({p.slope_x:.3f}, {p.slope_y:.3f})) cannot be rendered: {exc}"
            ) from None

    def write_calibration(self, path: str | Path) -> Path:
        """The calibration YAML the vision core reads (``StereoCalibration.load``)."""
        return self.calibration.write_yaml(path)

    def _next_gain(self) -> float:
        cam = self.world.config.camera
        lo, hi = cam.lighting_range
        self._gain = float(np.clip(self._gain + self._rng.normal(0, cam.lighting_drift_sd), lo, hi))
        return self._gain

    def render_now(self) -> tuple[np.ndarray, np.ndarray]:
        height, colour = self.scene.update()
        tip = self.world.state().pose.tip_mm
        drill = DrillBit(tip_mm=tip, radius_mm=self.drill_radius_mm)
        # After the first frame: trace anew only what the scene changed inside the animated
        # square, and give the whole square this frame's gain and noise.
        changed = refresh = None
        if self._animate is not None and self._rendered_once:
            refresh = self._animate
            changed = _clip(self.scene.take_changed(), self._animate)
        self._rendered_once = True
        return self.renderer.render(
            colour,
            height,
            drill=drill,
            gain=self._next_gain(),
            noise_sigma=self.noise_sigma,
            changed=changed,
            refresh=refresh,
        )

    def read(self) -> StereoFrame | None:
        p = self._pace
        if p.frozen():
            return p.last
        if not p.due():
            return None
        w = self.world
        if p.last is not None and w.faults.specs and w.faults.active("stereo_repeat", w.t):
            utime, seq = p.stamp()  # the last images again, as a new frame
            p.last = StereoFrame(utime, seq, p.last.left, p.last.right)
            return p.last
        left, right = self.render_now()
        utime, seq = p.stamp()
        p.last = StereoFrame(utime, seq, left, right)
        return p.last


class OverviewCameraSource:
    """The 4K overview camera: ``rendering.overview_renderer`` fed with the groove's completion."""

    def __init__(self, world: WorldView, *, fps: float = 30.0, renderer: Any = None) -> None:
        self.world = world
        self.renderer = renderer or self._renderer(world)
        self._pace = _Pacing(world, fps)

    @staticmethod
    def _renderer(world: WorldView) -> OverviewRenderer:
        """The specimen's overview: an egg as ever (``random_egg``); bone with the specimen's
        own curvature; the path radius and look from ``world.config.specimen``."""
        spec = world.config.specimen
        surface = None
        if spec.look == "bone":
            p = world.state().geometry.params
            surface = EggSurface.of_geometry(
                p.radius_minor_mm, p.radius_major_mm, (p.slope_x, p.slope_y)
            )
        return OverviewRenderer.for_specimen(
            world.seed, path_radius_mm=spec.path_radius_mm, look=spec.look, surface=surface
        )

    @property
    def calibration(self) -> Any:
        """The overview camera model (``OverviewCalibration``; ``.save(path)`` writes it)."""
        return self.renderer.calib

    def write_calibration(self, path: str | Path) -> Path:
        return self.renderer.calib.save(path)

    def render_now(self) -> np.ndarray:
        state = self.world.state()
        g = state.groove
        # The renderer samples at 2 pi i / M; our bins are centred half a bin later.
        comp = 0.5 * (g.completion() + np.roll(g.completion(), 1))
        thick = 0.5 * (g.thickness + np.roll(g.thickness, 1))
        tip = np.asarray(state.pose.tip_mm)
        return self.renderer.render(comp, thickness_mm=thick, drill_tip_mm=tip)

    def read(self) -> OverviewFrame | None:
        p = self._pace
        if p.frozen():
            return p.last
        if not p.due():
            return None
        image = self.render_now()
        utime, seq = p.stamp()
        p.last = OverviewFrame(utime, seq, image)
        return p.last
