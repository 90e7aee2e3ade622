"""The simulated 4K overview camera's renderer: the egg seen from above.

The image shows the shell (colour, mottling, grain, pores, speckles, curvature shading, a soft
highlight, vignetting) and the groove along the drilling circle (r = 4 mm). The groove's look at
each angle follows its completion level c (groove depth as a fraction of the local shell
thickness): the floor lets the membrane show through the thinning shell, the groove widens as a
ball burr of radius ``bit_radius_mm`` sinks in, and its walls catch the light. The groove is
drawn as it would be in a shell of nominal thickness at that fraction (so the look depends on c,
as a labeller judges it); the local thickness only tints the see-through a little. All of these
cues follow the *apparent* completion ``apparent_completion(c)``, which tracks c up to about
0.7 and then saturates near 0.8: the shell is semi-transparent and looks much the same from
80 % to cut-through, which is the premise of the paper (palpation decides beyond that).

Completion input: an array of M values (e.g. 720) sampled at angles 2*pi*i/M (0 at +x,
counter-clockwise seen from above), linearly interpolated around the circle
(``ards.completion.ring``). 32 values are the 32 sample points themselves.

The camera (``overview_camera``) and the egg's look (``overview_look``) are inputs. The renderer
projects the task plane z = 0; the egg's curvature enters the shading only (at 500 mm working
distance the parallax of the curved surface is well under a pixel at the groove). The renderer
needs a calibration without lens distortion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from ards.completion.calibration import OverviewCalibration
from ards.completion.ring import periodic_interp
from ards.drill_path import RADIUS_MM as PATH_RADIUS_MM

from sim_devices.rendering.bone import suture_shade, vascular_tint
from sim_devices.rendering.drill import DrillBit
from sim_devices.rendering.overview_camera import (
    IMAGE_SIZE,
    PIXELS_PER_MM,
    default_camera,
    random_camera,
)
from sim_devices.rendering.overview_look import BoneLook, EggSurface, Lighting, ShellLook
from sim_devices.rendering.textures import smooth_noise

NOMINAL_THICKNESS_MM = 0.35  # the groove is drawn for this thickness (see _draw_groove)
LOWRES = 4  # the smooth shell layers are computed at 1/LOWRES resolution and upsampled


def apparent_completion(c: np.ndarray | float) -> np.ndarray:
    """What the image shows of completion level c: equal to c up to 0.7, saturating at 0.8."""
    c = np.clip(np.asarray(c, dtype=np.float32), 0.0, 1.0)
    knee = np.float32(0.7)
    return np.where(c <= knee, c, knee + np.float32(0.1) * np.tanh((c - knee) / np.float32(0.1)))


@dataclass
class OverviewRenderer:
    """Renders 2160x3840 BGR overview frames of one egg (fixed pose, shell and texture).

    The static part (shell, lighting, texture) is computed once; ``render`` adds the groove for
    the given completion state, the optional drill bit, a small lighting flicker and sensor
    noise: about 0.07 s per frame on one free core (set-up: about 0.4 s per egg).
    """

    calib: OverviewCalibration = field(default_factory=default_camera)
    look: ShellLook = field(default_factory=ShellLook)
    lighting: Lighting = field(default_factory=Lighting)
    surface: EggSurface = field(default_factory=EggSurface)
    seed: int = 0
    bit_radius_mm: float = 0.25
    path_radius_mm: float = PATH_RADIUS_MM

    def __post_init__(self) -> None:
        if np.any(np.abs(np.asarray(self.calib.dist)) > 0):
            raise ValueError("the overview renderer needs a calibration without lens distortion")
        if tuple(self.calib.image_size) != IMAGE_SIZE:
            raise ValueError(f"the overview renderer makes {IMAGE_SIZE} frames")
        self._rng = np.random.default_rng([self.seed, 0x0E1])
        self._H = self.calib.homography()
        self._H_inv = np.linalg.inv(self._H)
        self._static = self._render_static()
        self._groove = self._groove_geometry()
        self._frames = 0

    @classmethod
    def random_egg(cls, seed: int) -> OverviewRenderer:
        """An egg with its own pose, shell, lighting and curvature, all drawn from ``seed``."""
        rng = np.random.default_rng([seed, 0x0E66])
        return cls(
            calib=random_camera(rng),
            look=ShellLook.random(rng),
            lighting=Lighting.random(rng),
            surface=EggSurface.random(rng),
            seed=seed,
        )

    @classmethod
    def for_specimen(
        cls,
        seed: int,
        *,
        path_radius_mm: float = PATH_RADIUS_MM,
        look: str = "eggshell",
        surface: EggSurface | None = None,
    ) -> OverviewRenderer:
        """A specimen drawn from ``seed``: ``random_egg(seed)`` itself for an eggshell with the
        egg's path radius; otherwise the same draw with the ``look`` ("eggshell" or "bone"),
        the camera zoomed in by 4 mm / r for a path smaller than the egg's (a 17.5 mm field
        for r = 2 mm, a mouse skull's width and a half), a calibration made for that path and
        ``surface`` (the specimen's own curvature; default: a random egg's, or for bone a
        random skull's, 5-10 mm)."""
        if look == "eggshell" and path_radius_mm == PATH_RADIUS_MM and surface is None:
            return cls.random_egg(seed)
        if look not in ("eggshell", "bone"):
            raise ValueError(f"look = {look!r}: one of eggshell, bone")
        rng = np.random.default_rng([seed, 0x0E66])
        zoom = max(1.0, PATH_RADIUS_MM / path_radius_mm)
        calib = random_camera(rng, PIXELS_PER_MM * zoom, radius_mm=path_radius_mm)
        shell = ShellLook.random(rng)
        lighting = Lighting.random(rng)
        egg_surface = EggSurface.random(rng)
        if look == "bone" and surface is None:  # a mouse skull's curvature, 5-10 mm
            egg_surface = EggSurface(float(rng.uniform(5.0, 10.0)), tuple(rng.normal(0, 0.6, 2)))  # type: ignore[arg-type]
        return cls(
            calib=calib,
            look=BoneLook.random_bone(rng, path_radius_mm) if look == "bone" else shell,
            lighting=lighting,
            surface=surface or egg_surface,
            seed=seed,
            path_radius_mm=path_radius_mm,
        )

    # --- geometry helpers -------------------------------------------------------------------
    def _pixels_to_task(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Hi = self._H_inv
        w = Hi[2, 0] * u + Hi[2, 1] * v + Hi[2, 2]
        x = (Hi[0, 0] * u + Hi[0, 1] * v + Hi[0, 2]) / w
        y = (Hi[1, 0] * u + Hi[1, 1] * v + Hi[1, 2]) / w
        return x.astype(np.float32), y.astype(np.float32)

    def _mm_per_px(self) -> float:
        return 1.0 / self.calib.pixels_per_mm()

    # --- the static shell -------------------------------------------------------------------
    def _render_static(self) -> np.ndarray:
        W, H = IMAGE_SIZE
        h, w = H // LOWRES, W // LOWRES
        rng = self._rng
        look, light = self.look, self.lighting
        # Task-plane coordinates of the low-resolution grid (pixel centres).
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
        u = (uu + 0.5) * LOWRES - 0.5
        v = (vv + 0.5) * LOWRES - 0.5
        x, y = self._pixels_to_task(u, v)
        n = self.surface.normals(x, y)
        ldir = light.direction()
        ndotl = np.clip(n @ ldir.astype(np.float32), 0.0, None)
        shade = (
            np.float32(1)
            * (light.ambient + (1 - light.ambient) * ndotl)
            / (light.ambient + (1 - light.ambient) * ldir[2])
        )
        # A soft highlight (the ring light's reflection) somewhere near the window.
        hx, hy = rng.normal(0, 6, size=2)
        hs = rng.uniform(3, 8)
        shade = shade + light.highlight * np.exp(-((x - hx) ** 2 + (y - hy) ** 2) / (2 * hs * hs))
        # Vignetting towards the corners.
        rr = ((u - W / 2) / (W / 2)) ** 2 + ((v - H / 2) / (W / 2)) ** 2
        shade = shade * (1 - light.vignetting * rr)
        mottle = 1 + look.mottle * (
            0.7 * smooth_noise(rng, (h, w), 60) + 0.3 * smooth_noise(rng, (h, w), 12)
        )
        colour = np.asarray(look.base_bgr, dtype=np.float32) * np.asarray(
            light.tint_bgr, np.float32
        )
        img = (shade * mottle)[..., None] * colour
        if isinstance(look, BoneLook):
            # The skull's sutures and the pink of its vessels (a stream of their own, so a
            # bone look leaves the rest of the draw as a shell's).
            vessels = smooth_noise(np.random.default_rng([self.seed, 0xB0E]), (h, w), 30)
            img *= suture_shade(x, y, look.sutures)[..., None]
            img *= vascular_tint(vessels, look.vascular)
        # Brown-egg speckles: soft spots of the speckle colour.
        px_per_mm_low = self.calib.pixels_per_mm() / LOWRES
        area_mm2 = (W * H) / self.calib.pixels_per_mm() ** 2
        count = rng.poisson(look.speckles_per_mm2 * area_mm2)
        if count:
            spots = np.zeros((h, w), np.float32)
            sx = rng.integers(0, w, count)
            sy = rng.integers(0, h, count)
            spots[sy, sx] = rng.uniform(0.5, 1.0, count)
            spots = cv2.GaussianBlur(spots, (0, 0), max(0.15 * px_per_mm_low, 0.8))
            spots = np.clip(spots / max(float(spots.max()), 1e-6) * 1.5, 0, 1)
            speck = np.asarray(look.speckle_bgr, np.float32) * np.asarray(
                light.tint_bgr, np.float32
            )
            img = img * (1 - spots[..., None]) + (shade * spots)[..., None] * speck
        img = (img * light.gain).astype(np.float32)
        full = cv2.resize(img, (W, H), interpolation=cv2.INTER_LINEAR)
        # Fine grain and pores at full resolution, applied as one multiplicative layer.
        grain = rng.integers(-64, 64, size=(H, W), dtype=np.int8).astype(np.float32)
        grain *= np.float32(look.grain / 37.0 * 2.2)  # ~unit std after the blur, times the contrast
        pores = rng.poisson(look.pores_per_mm2 * area_mm2)
        py = rng.integers(0, H, pores)
        px = rng.integers(0, W, pores)
        grain[py, px] -= rng.uniform(1.5, 4.0, pores).astype(np.float32)
        grain = cv2.GaussianBlur(grain, (0, 0), 1.0)
        grain += np.float32(1.0)
        full *= grain[..., None]
        return cv2.convertScaleAbs(full)  # saturating cast to uint8 (values are >= 0)

    # --- the groove -------------------------------------------------------------------------
    def _groove_geometry(self) -> dict[str, np.ndarray | tuple[int, int, int, int]]:
        """Per-pixel polar coordinates of the annulus where the groove can be (computed once)."""
        W, H = IMAGE_SIZE
        r = self.path_radius_mm
        reach = r + self.bit_radius_mm + 0.2
        a = np.linspace(0, 2 * math.pi, 64, endpoint=False)
        ring = self.calib.project(np.stack([reach * np.cos(a), reach * np.sin(a)], axis=1))
        x0 = int(max(0, math.floor(ring[:, 0].min()) - 2))
        x1 = int(min(W, math.ceil(ring[:, 0].max()) + 3))
        y0 = int(max(0, math.floor(ring[:, 1].min()) - 2))
        y1 = int(min(H, math.ceil(ring[:, 1].max()) + 3))
        vv, uu = np.mgrid[y0:y1, x0:x1].astype(np.float32)
        x, y = self._pixels_to_task(uu, vv)
        rho = np.hypot(x, y)
        s = rho - np.float32(r)
        inside = np.abs(s) < self.bit_radius_mm + 0.05
        iy, ix = np.nonzero(inside)
        theta = np.arctan2(y[inside], x[inside]).astype(np.float32)
        n = self.surface.normals(x[inside], y[inside]).astype(np.float32)
        return {
            "roi": (x0, y0, x1, y1),
            "iy": iy,
            "ix": ix,
            "s": s[inside].astype(np.float32),
            "theta": theta,
            "cos": np.cos(theta),
            "sin": np.sin(theta),
            "normal": n,
            "dust": self._rng.random(theta.size, dtype=np.float32),
        }

    def _draw_groove(
        self,
        img: np.ndarray,
        completion: np.ndarray,
        thickness_mm: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        g = self._groove
        look, light = self.look, self.lighting
        rb = np.float32(self.bit_radius_mm)
        theta = g["theta"]
        c_app = apparent_completion(periodic_interp(completion, theta))
        # The look follows the fraction c (the groove is drawn for a shell of nominal
        # thickness); the actual thickness only tints it: a thinner shell is a little more
        # translucent.
        t = periodic_interp(thickness_mm, theta)
        tnom = np.float32(NOMINAL_THICKNESS_MM)
        depth_centre = c_app * tnom  # apparent depth of the burr's lowest point, mm
        s = g["s"]
        inside_ball = np.maximum(rb * rb - s * s, 0)
        root = np.sqrt(inside_ball)
        depth = np.maximum(depth_centre - rb + root, 0)
        cut = depth > 0
        frac = np.where(cut, depth / tnom, 0)
        # See-through: the floor takes the membrane's colour as the remaining shell thins.
        w = (
            look.see_through_strength
            * np.clip(frac / 0.8, 0, 1)
            * np.clip((tnom / t) ** 0.3, 0.8, 1.2)
        )
        ratio = np.asarray(look.see_through_bgr, np.float32) / np.asarray(look.base_bgr, np.float32)
        mult = (1 - w)[:, None] + w[:, None] * ratio[None, :]
        # Walls: the cut surface tilts radially; Lambert shading relative to the local shell.
        slope = np.where(cut, -s / np.maximum(root, 1e-3), 0)  # d(depth)/ds
        slope = np.clip(slope, -4, 4)
        ldir = light.direction().astype(np.float32)
        nrm = g["normal"]
        base_dot = np.clip(nrm @ ldir, 0.05, None)
        # Wall normal: the shell normal tilted by the slope (the walls face the centre line).
        wall_n = nrm + np.stack([slope * g["cos"], slope * g["sin"], np.zeros_like(slope)], axis=1)
        wall_n /= np.linalg.norm(wall_n, axis=1, keepdims=True)
        wall_dot = np.clip(wall_n @ ldir, 0.0, None)
        amb = np.float32(light.ambient)
        shade = (amb + (1 - amb) * wall_dot) / (amb + (1 - amb) * base_dot)
        mult *= shade[:, None]
        # Bone dust: bright flecks near the rims of a fresh cut; a new pattern every frame.
        rim = cut & (depth < 0.3 * np.maximum(depth_centre, 1e-3))
        fleck = (g["dust"] < look.dust * 0.5 * c_app) & rim & (rng.random(s.size) < 0.5)
        iy, ix = g["iy"], g["ix"]
        x0, y0, x1, y1 = g["roi"]
        region = img[y0:y1, x0:x1]
        px = region[iy, ix].astype(np.float32) * mult
        px[fleck] = px[fleck] * 0.5 + 0.5 * 245.0 * light.gain
        region[iy, ix] = np.clip(px, 0, 255).astype(np.uint8)

    def _draw_drill(self, img: np.ndarray, bit: DrillBit) -> None:
        """The drill from above: first the shank's shadow (a band cast along the light from the
        tip's height up the shank), then the shank and burr, metallic grey with a highlight."""
        tip_mm = np.asarray(bit.tip_mm, dtype=np.float64)
        ldir = self.lighting.direction()
        cast = ldir[:2] / max(ldir[2], 0.2)  # ground offset of the shadow per mm of height
        z_tip = max(float(tip_mm[2]), 0.0)
        ppm = self.calib.pixels_per_mm()
        r_px = max(1, int(bit.shank_radius_mm * ppm))
        ends = [
            tip_mm[:2] - cast * (z_tip + bit.shank_offset_mm),
            tip_mm[:2] - cast * (z_tip + 25.0),
        ]
        a, b = self.calib.project(np.array(ends))
        h, w = img.shape[:2]
        x0 = int(max(0, min(a[0], b[0]) - r_px - 2))
        x1 = int(min(w, max(a[0], b[0]) + r_px + 3))
        y0 = int(max(0, min(a[1], b[1]) - r_px - 2))
        y1 = int(min(h, max(a[1], b[1]) + r_px + 3))
        if x1 > x0 and y1 > y0:
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            pa = (int(a[0]) - x0, int(a[1]) - y0)
            pb = (int(b[0]) - x0, int(b[1]) - y0)
            cv2.line(mask, pa, pb, 255, 2 * r_px, cv2.LINE_AA)
            cv2.circle(mask, pa, r_px, 255, -1, cv2.LINE_AA)
            dark = 1.0 - (1.0 - self.lighting.ambient * 0.9) * (mask.astype(np.float32) / 255.0)
            region = img[y0:y1, x0:x1]
            region[:] = (region.astype(np.float32) * dark[..., None]).astype(np.uint8)
        tip_px, glint_px = self.calib.project(
            np.array([[*tip_mm[:2], z_tip], [*(tip_mm[:2] + 0.3 * ldir[:2]), z_tip]])
        )
        centre = (int(tip_px[0]), int(tip_px[1]))
        glint = (int(glint_px[0]), int(glint_px[1]))
        cv2.circle(img, centre, r_px, (150, 150, 155), -1, cv2.LINE_AA)
        cv2.circle(img, glint, int(0.35 * ppm), (215, 215, 220), -1, cv2.LINE_AA)
        cv2.circle(img, centre, int(bit.radius_mm * ppm), (95, 100, 105), -1, cv2.LINE_AA)

    # --- the frame --------------------------------------------------------------------------
    def render(
        self,
        completion: np.ndarray,
        thickness_mm: float | np.ndarray = 0.35,
        drill_tip_mm: np.ndarray | None = None,
        frame_seed: int | None = None,
        drill: DrillBit | None = None,
    ) -> np.ndarray:
        """One 2160x3840x3 uint8 BGR frame.

        completion: M levels 0..1 at angles 2*pi*i/M (e.g. 720 bins, or the 32 sample points).
        thickness_mm: the local shell thickness, a scalar or M' values around the circle.
        drill_tip_mm: the tip (x, y, z) in the task frame to draw the default drill bit there,
        or None; ``drill``: a bit to draw instead (at its own tip).
        frame_seed: seeds this frame's noise; by default the egg seed and a frame counter.
        """
        comp = np.asarray(completion, dtype=np.float32).ravel()
        if comp.size == 0 or not np.all(np.isfinite(comp)):
            raise ValueError("completion must be a non-empty array of finite levels")
        thick = np.atleast_1d(np.asarray(thickness_mm, dtype=np.float32)).ravel()
        if np.any(thick <= 0):
            raise ValueError("thickness_mm must be positive")
        if frame_seed is None:
            frame_seed = self._frames
        self._frames += 1
        rng = np.random.default_rng([self.seed, 0xF4A, int(frame_seed)])
        # A small flicker of the light, then the groove, the drill and sensor noise.
        img = cv2.convertScaleAbs(self._static, alpha=float(rng.normal(1.0, 0.01)))
        self._draw_groove(img, np.clip(comp, 0, 1), thick, rng)
        if drill is None and drill_tip_mm is not None:
            x, y, z = (float(v) for v in np.asarray(drill_tip_mm, dtype=np.float64))
            drill = DrillBit(tip_mm=(x, y, z))
        if drill is not None:
            self._draw_drill(img, drill)
        # Luminance noise, uniform with the given std, a new field every frame.
        k = max(1, round(self.lighting.noise_std * math.sqrt(3)))
        noise = rng.integers(-k, k + 1, size=img.shape[:2], dtype=np.int8)
        noise3 = cv2.cvtColor(noise.view(np.uint8), cv2.COLOR_GRAY2BGR).view(np.int8)
        return cv2.add(img, noise3, dtype=cv2.CV_8U)
