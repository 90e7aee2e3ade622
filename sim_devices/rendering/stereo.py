"""The simulated MSCS's fast stereo renderer.

The scene lives on a task-frame grid (``TaskGrid``: mm, z up, origin at the drilling circle's
centre): a height map (float32 mm) and a colour map (uint8 BGR, the shell as seen from above).
Both may change every frame. ``StereoRenderer`` precomputes, once per calibration and base
surface, every pixel's ray and where it meets the base surface; a frame then refines each ray's
hit against the current height map with two fixed-point steps (each one ``cv2.remap``) and samples
the colour map with one more ``cv2.remap`` per image. The drill bit (a vertical cylinder ending at
the tip) and its shadow are drawn exactly (ray-cylinder and shadow-ray tests) inside their
bounding boxes only. Then lighting gain, optical blur and sensor noise.

Typical use::

    calib = simulated_calibration()  # sim_devices.rendering.mscs_rig
    calib.write_yaml("mscs.yaml")
    grid = TaskGrid.covering(calib)  # or coverage.scene_grid(calib, surface) for a curved one
    base = np.zeros(grid.shape, np.float32)
    renderer = StereoRenderer(calib, grid, base, seed=1)
    colour = shell_texture(grid, seed=1)  # sim_devices.rendering.textures
    left, right = renderer.render(height=base, colour=colour, noise_sigma=1.5)
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from ards.vision.mscs_calibration import MscsCalibration

from sim_devices.rendering.coverage import FIXED_POINT_STEPS
from sim_devices.rendering.drill import DrillBit
from sim_devices.rendering.mscs_rig import pixel_rays
from sim_devices.rendering.task_grid import TaskGrid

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


class _CameraPrecomp:
    """Per-camera, per-pixel ray data in grid units, computed once per calibration and base."""

    def __init__(self, calib: MscsCalibration, cam: int, grid: TaskGrid, base: np.ndarray):
        w, h = calib.image_size
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        origin, dirs = pixel_rays(calib, cam, np.stack([u.ravel(), v.ravel()], axis=1))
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
        # A curved surface's edges converge slower (coverage.MAX_CONTRACTION); a flat one stops
        # after a few steps.
        for _ in range(FIXED_POINT_STEPS):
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
                "use sim_devices.rendering.coverage.scene_grid(calib, surface)"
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
