"""The simulated 4K overview camera: its camera model and a renderer of the egg seen from above.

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
counter-clockwise seen from above), linearly interpolated around the circle. 32 values are the
32 sample points themselves.

Camera model: ``ards.completion.calibration.OverviewCalibration`` (a pinhole model saved as
JSON, the file a real rig would have too); ``random_camera`` adds the pose variation between
eggs. The renderer projects the task plane z = 0; the egg's curvature enters the shading only
(at 500 mm working distance the parallax of the curved surface is well under a pixel at the
groove). The renderer needs a calibration without lens distortion.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from ards.completion.calibration import OverviewCalibration, sample_points_px
from ards.completion.dataset import DatasetWriter
from ards.drill_path import RADIUS_MM as PATH_RADIUS_MM
from ards.drill_path import sample_angles

IMAGE_SIZE = (3840, 2160)  # width, height
PIXELS_PER_MM = 110.0  # 4K over a ~35 mm field, as with a 75 mm macro lens at ~500 mm
WORKING_DISTANCE_MM = 500.0
NOMINAL_THICKNESS_MM = 0.35  # the groove is drawn for this thickness (see _draw_groove)
LOWRES = 4  # the smooth shell layers are computed at 1/LOWRES resolution and upsampled


def apparent_completion(c: np.ndarray | float) -> np.ndarray:
    """What the image shows of completion level c: equal to c up to 0.7, saturating at 0.8."""
    c = np.clip(np.asarray(c, dtype=np.float32), 0.0, 1.0)
    knee = np.float32(0.7)
    return np.where(c <= knee, c, knee + np.float32(0.1) * np.tanh((c - knee) / np.float32(0.1)))


def default_camera() -> OverviewCalibration:
    """The nominal overview camera: straight down, task x to the right, task y up the image."""
    w, h = IMAGE_SIZE
    f = PIXELS_PER_MM * WORKING_DISTANCE_MM
    K = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
    rvec = np.array([math.pi, 0.0, 0.0])  # 180 deg about x: camera z looks down, image y = -task y
    return OverviewCalibration(
        IMAGE_SIZE, K, np.zeros(5), rvec, np.array([0.0, 0.0, WORKING_DISTANCE_MM])
    )


def random_camera(rng: np.random.Generator) -> OverviewCalibration:
    """The nominal camera with the variation between eggs and set-ups: the egg placed up to a
    few mm off centre, a few degrees of yaw and tilt, and +-3 % working distance."""
    w, h = IMAGE_SIZE
    dist_mm = WORKING_DISTANCE_MM * rng.uniform(0.97, 1.03)
    f = PIXELS_PER_MM * WORKING_DISTANCE_MM * rng.uniform(0.99, 1.01)
    cx = (w - 1) / 2 + rng.normal(0, 8)
    cy = (h - 1) / 2 + rng.normal(0, 8)
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    yaw = rng.uniform(-math.radians(12), math.radians(12))
    tilt = rng.normal(0, math.radians(2.0), size=2)
    R_down, _ = cv2.Rodrigues(np.array([math.pi, 0.0, 0.0]))
    R_yaw, _ = cv2.Rodrigues(np.array([0.0, 0.0, yaw]))
    R_tilt, _ = cv2.Rodrigues(np.array([tilt[0], tilt[1], 0.0]))
    R = R_tilt @ R_down @ R_yaw
    rvec, _ = cv2.Rodrigues(R)
    offset = rng.normal(0, 1.2, size=2)  # where the task origin sits in the camera's view, mm
    tvec = np.array([offset[0], offset[1], dist_mm])
    return OverviewCalibration(IMAGE_SIZE, K, np.zeros(5), rvec.ravel(), tvec)


@dataclass
class ShellLook:
    """The colour and texture of one egg's shell (BGR values are 0..255 under unit light)."""

    base_bgr: tuple[float, float, float] = (200.0, 215.0, 228.0)
    mottle: float = 0.05  # low-frequency brightness variation (fraction)
    grain: float = 0.03  # fine grain contrast (fraction)
    pores_per_mm2: float = 6.0  # small dark pores
    speckles_per_mm2: float = 0.0  # brown-egg speckles
    speckle_bgr: tuple[float, float, float] = (110.0, 130.0, 165.0)
    # The membrane and contents seen through a thin shell.
    see_through_bgr: tuple[float, float, float] = (120.0, 120.0, 150.0)
    see_through_strength: float = 0.85  # how much the floor takes the see-through colour at 0.8
    dust: float = 0.25  # bone dust on the groove rims (0 = clean)

    @classmethod
    def random(cls, rng: np.random.Generator) -> ShellLook:
        brown = rng.random() < 0.4
        if brown:
            base = (rng.uniform(110, 160), rng.uniform(145, 185), rng.uniform(185, 230))
            speck = rng.uniform(0.0, 1.5)
        else:
            v = rng.uniform(195, 235)
            base = (v - rng.uniform(0, 20), v - rng.uniform(-5, 8), v + rng.uniform(-5, 10))
            speck = rng.uniform(0.0, 0.2)
        dark = float(rng.uniform(0.55, 0.8))  # speckles: darker and browner than the shell
        dim = rng.uniform(0.5, 0.62)  # eggs differ in translucency, within limits
        see = (
            base[0] * dim * rng.uniform(0.95, 1.05),
            base[1] * dim * rng.uniform(0.9, 1.0),
            base[2] * dim * 1.05,
        )
        return cls(
            base_bgr=tuple(float(min(v, 250.0)) for v in base),  # type: ignore[arg-type]
            mottle=float(rng.uniform(0.02, 0.09)),
            grain=float(rng.uniform(0.015, 0.05)),
            pores_per_mm2=float(rng.uniform(2.0, 12.0)),
            speckles_per_mm2=float(speck),
            speckle_bgr=(base[0] * dark * 0.7, base[1] * dark * 0.85, base[2] * dark),
            see_through_bgr=see,  # type: ignore[arg-type]
            see_through_strength=float(rng.uniform(0.8, 0.92)),
            dust=float(rng.uniform(0.0, 0.5)),
        )


@dataclass
class Lighting:
    """A key light from above plus ambient, with a gain and a colour tint."""

    azimuth_rad: float = math.radians(135.0)
    elevation_rad: float = math.radians(60.0)
    ambient: float = 0.45
    gain: float = 1.0
    tint_bgr: tuple[float, float, float] = (1.0, 1.0, 1.0)
    highlight: float = 0.08  # a soft reflection of the ring light
    vignetting: float = 0.15  # brightness lost at the image corners
    noise_std: float = 2.0  # sensor noise, grey levels

    @classmethod
    def random(cls, rng: np.random.Generator) -> Lighting:
        return cls(
            azimuth_rad=float(rng.uniform(0, 2 * math.pi)),
            elevation_rad=float(rng.uniform(math.radians(40), math.radians(85))),
            ambient=float(rng.uniform(0.3, 0.65)),
            gain=float(rng.uniform(0.8, 1.1)),
            tint_bgr=tuple(float(v) for v in rng.uniform(0.93, 1.07, size=3)),  # type: ignore[arg-type]
            highlight=float(rng.uniform(0.0, 0.15)),
            vignetting=float(rng.uniform(0.05, 0.25)),
            noise_std=float(rng.uniform(1.0, 4.0)),
        )

    def direction(self) -> np.ndarray:
        ce = math.cos(self.elevation_rad)
        return np.array(
            [
                ce * math.cos(self.azimuth_rad),
                ce * math.sin(self.azimuth_rad),
                math.sin(self.elevation_rad),
            ]
        )


@dataclass
class EggSurface:
    """The shell near the window: a sphere of radius ``radius_mm`` whose apex is at
    ``apex_mm`` in the task plane (so the surface at the window is tilted)."""

    radius_mm: float = 21.0
    apex_mm: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def random(cls, rng: np.random.Generator) -> EggSurface:
        return cls(float(rng.uniform(17.0, 25.0)), tuple(rng.normal(0, 2.5, size=2)))  # type: ignore[arg-type]

    def normals(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Unit normals (..., 3) at task-plane points."""
        dx = x - self.apex_mm[0]
        dy = y - self.apex_mm[1]
        r2 = np.minimum(dx * dx + dy * dy, (0.97 * self.radius_mm) ** 2)
        nz = np.sqrt(self.radius_mm**2 - r2)
        n = np.stack([dx, dy, nz], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


@dataclass
class DrillBit:
    """The drill seen from above: burr and shank at the tip, shadow cast along the light."""

    burr_radius_mm: float = 0.25
    shank_radius_mm: float = 1.17  # 2.35 mm shank
    shank_offset_mm: float = 0.8  # the shank widens this far above the burr


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma_px: float) -> np.ndarray:
    """Zero-mean, unit-std Gaussian-blurred noise."""
    n = rng.standard_normal(shape).astype(np.float32)
    n = cv2.GaussianBlur(n, (0, 0), sigma_px)
    return n / max(float(n.std()), 1e-6)


def periodic_interp(values: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Values sampled at angles 2*pi*i/M, linearly interpolated (periodically) at ``theta``."""
    v = np.asarray(values, dtype=np.float32).ravel()
    m = v.size
    if m == 0:
        raise ValueError("need at least one value around the circle")
    pos = (np.asarray(theta, dtype=np.float32) % np.float32(2 * math.pi)) * np.float32(
        m / (2 * math.pi)
    )
    i0 = np.floor(pos).astype(np.int64) % m
    frac = pos - np.floor(pos)
    return v[i0] * (1 - frac) + v[(i0 + 1) % m] * frac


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
            0.7 * _smooth_noise(rng, (h, w), 60) + 0.3 * _smooth_noise(rng, (h, w), 12)
        )
        colour = np.asarray(look.base_bgr, dtype=np.float32) * np.asarray(
            light.tint_bgr, np.float32
        )
        img = (shade * mottle)[..., None] * colour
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

    def _draw_drill(self, img: np.ndarray, tip_mm: np.ndarray, bit: DrillBit) -> None:
        """The drill from above: first the shank's shadow (a band cast along the light from the
        tip's height up the shank), then the shank and burr, metallic grey with a highlight."""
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
        cv2.circle(img, centre, int(bit.burr_radius_mm * ppm), (95, 100, 105), -1, cv2.LINE_AA)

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
        drill_tip_mm: the tip (x, y, z) in the task frame to draw the drill in view, or None.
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
        if drill_tip_mm is not None:
            self._draw_drill(img, np.asarray(drill_tip_mm, dtype=np.float64), drill or DrillBit())
        # Luminance noise, uniform with the given std, a new field every frame.
        k = max(1, round(self.lighting.noise_std * math.sqrt(3)))
        noise = rng.integers(-k, k + 1, size=img.shape[:2], dtype=np.int8)
        noise3 = cv2.cvtColor(noise.view(np.uint8), cv2.COLOR_GRAY2BGR).view(np.int8)
        return cv2.add(img, noise3, dtype=cv2.CV_8U)


# --- completion states for datasets and tests ---------------------------------------------------
COMPLETION_KINDS = ("even", "uneven", "partial_lap", "bridges", "irregular")


def random_completion(rng: np.random.Generator, bins: int = 720) -> np.ndarray:
    """A plausible per-angle completion state (``bins`` values, 0..1), see ``random_state``."""
    return random_state(rng, bins)[0]


def random_state(rng: np.random.Generator, bins: int = 720) -> tuple[np.ndarray, str]:
    """A completion state and its kind: an even groove, a smoothly uneven one, a partial lap
    (a deeper arc), bridges (narrow shallow spots in a deep groove) or a fully irregular one."""
    theta = np.arange(bins) * (2 * math.pi / bins)
    kind = str(rng.choice(COMPLETION_KINDS, p=[0.15, 0.25, 0.2, 0.2, 0.2]))
    level = float(rng.uniform(0.0, 1.0))

    def fourier(amp: float, orders: int = 3) -> np.ndarray:
        out = np.zeros(bins)
        for k in range(1, orders + 1):
            out += rng.normal(0, amp / k) * np.cos(k * theta + rng.uniform(0, 2 * math.pi))
        return out

    def arc(start: float, span: float, edge: float) -> np.ndarray:
        """1 inside the arc [start, start+span], 0 outside, with smooth edges (rad)."""
        d = (theta - start) % (2 * math.pi)
        rise = np.clip(d / edge, 0, 1)
        fall = np.clip((span - d) / edge, 0, 1)
        return np.minimum(rise, fall) * (d <= span)

    if kind == "even":
        c = np.full(bins, level) + fourier(0.02)
    elif kind == "uneven":
        c = level + fourier(rng.uniform(0.05, 0.2))
    elif kind == "partial_lap":
        low = rng.uniform(0.0, 0.8)
        extra = rng.uniform(0.1, 0.4)
        c = low + extra * arc(
            rng.uniform(0, 2 * math.pi), rng.uniform(0.5, 5.5), rng.uniform(0.1, 0.5)
        )
        c = c + fourier(0.03)
    elif kind == "bridges":
        c = rng.uniform(0.6, 1.0) + fourier(0.04)
        for _ in range(rng.integers(1, 4)):
            depth = rng.uniform(0.2, 0.9)
            span = rng.uniform(0.15, 0.6)
            c = c - depth * arc(rng.uniform(0, 2 * math.pi), span, span / 2.5)
    else:
        c = level + fourier(rng.uniform(0.2, 0.5), orders=6)
    return np.clip(c, 0.0, 1.0).astype(np.float32), kind


def random_thickness(rng: np.random.Generator, bins: int = 72) -> np.ndarray:
    """Shell thickness around the path, mm: 0.3 to 0.4 on average, varying smoothly."""
    theta = np.arange(bins) * (2 * math.pi / bins)
    t = np.full(bins, rng.uniform(0.3, 0.4))
    for k in (1, 2, 3):
        t += rng.normal(0, 0.02 / k) * np.cos(k * theta + rng.uniform(0, 2 * math.pi))
    return np.clip(t, 0.26, 0.44).astype(np.float32)


@dataclass
class LabelledFrame:
    """A rendered frame with its ground truth at the sample points (for datasets and tests)."""

    image: np.ndarray
    calib: OverviewCalibration
    points_px: np.ndarray  # (32, 2): as annotated (the calibration's points plus any jitter)
    levels: np.ndarray  # (32,): true completion at the sample points
    egg_seed: int
    frame_index: int
    kind: str
    drill_tip_mm: np.ndarray | None = None  # where the drill was drawn, if in view


def egg_seed_for(dataset_seed: int, egg_index: int) -> int:
    """Egg seeds of a dataset: disjoint between dataset seeds (up to 100000 eggs each)."""
    return int(dataset_seed) * 100_000 + int(egg_index)


def labelled_frames(
    seed: int,
    count: int,
    images_per_egg: int = 2,
    point_jitter_mm: float = 0.0,
    drill_fraction: float = 0.25,
) -> Iterator[LabelledFrame]:
    """``count`` frames of random eggs in random completion states, ``images_per_egg`` per egg.

    In ``drill_fraction`` of them the drill is in view, raised over the flap (within 1.5 mm of
    the centre, 1 to 15 mm up) as it is while the overview is rated: its shank stays clear of
    the sample points' patches, but its shadow may fall across the path."""
    renderer: OverviewRenderer | None = None
    thickness = np.zeros(1)
    for i in range(count):
        egg_index, frame_index = divmod(i, images_per_egg)
        egg = egg_seed_for(seed, egg_index)
        if renderer is None or frame_index == 0:
            renderer = OverviewRenderer.random_egg(egg)
            thickness = random_thickness(np.random.default_rng([egg, 0x7C]))
        rng = np.random.default_rng([egg, frame_index, 0x57A7E])
        comp, kind = random_state(rng)
        tip = None
        if rng.random() < drill_fraction:
            a, r = rng.uniform(0, 2 * math.pi), 1.5 * math.sqrt(rng.random())
            tip = np.array([r * math.cos(a), r * math.sin(a), rng.uniform(1.0, 15.0)])
        image = renderer.render(comp, thickness, drill_tip_mm=tip, frame_seed=frame_index)
        angles = sample_angles(renderer.calib.num_points)
        levels = periodic_interp(comp, angles).astype(np.float64)
        pts = sample_points_px(renderer.calib)
        if point_jitter_mm > 0:
            pts = pts + rng.normal(0, point_jitter_mm * renderer.calib.pixels_per_mm(), pts.shape)
        yield LabelledFrame(image, renderer.calib, pts, levels, egg, frame_index, kind, tip)


def write_dataset(
    out_dir: str | Path,
    images: int,
    seed: int,
    images_per_egg: int = 2,
    crop_margin_mm: float | None = 2.0,
    ext: str = ".png",
    point_jitter_mm: float = 0.03,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, object]:
    """Render a dataset in the ``ards.completion.dataset`` format. With ``crop_margin_mm`` the
    images are crops around the path (the margin beyond the points), else full 4K frames."""
    info = {
        "generator": "sim_devices.overview.write_dataset",
        "seed": seed,
        "images": images,
        "images_per_egg": images_per_egg,
        "egg_seeds": [egg_seed_for(seed, 0), egg_seed_for(seed, (images - 1) // images_per_egg)],
        "crop_margin_mm": crop_margin_mm,
        "point_jitter_mm": point_jitter_mm,
        "format": ext.lstrip("."),
    }
    kinds: dict[str, int] = {}
    with DatasetWriter(out_dir, info) as writer:
        for n, fr in enumerate(labelled_frames(seed, images, images_per_egg, point_jitter_mm)):
            img, pts = fr.image, fr.points_px
            origin = [0, 0]
            if crop_margin_mm is not None:
                m = crop_margin_mm * fr.calib.pixels_per_mm()
                h, w = img.shape[:2]
                x0, y0 = (max(0, int(v)) for v in np.floor(pts.min(axis=0) - m))
                x1 = min(w, int(np.ceil(pts[:, 0].max() + m)))
                y1 = min(h, int(np.ceil(pts[:, 1].max() + m)))
                img, pts, origin = img[y0:y1, x0:x1], pts - [x0, y0], [x0, y0]
            meta: dict[str, object] = {"egg_seed": fr.egg_seed, "frame": fr.frame_index}
            meta["kind"] = fr.kind
            if fr.drill_tip_mm is not None:
                meta["drill_tip_mm"] = np.round(fr.drill_tip_mm, 3).tolist()
            meta["crop_origin_px"] = origin
            writer.add(img, pts, fr.levels, meta, ext)
            kinds[fr.kind] = kinds.get(fr.kind, 0) + 1
            if progress:
                progress(n + 1, images)
    return {"out": str(out_dir), "images": images, "kinds": kinds, **info}
