"""The look of one specimen in the overview camera: its shell or bone, the lighting and its
curvature."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_devices.rendering.bone import Suture, random_sutures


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
class BoneLook(ShellLook):
    """A mouse skull's look: ivory bone with a pinkish vascular tint, a fine porous texture
    and sutures (thin darker seams, ``sim_devices.rendering.bone``); the dura and brain, pink
    and red, show through the thinning floor of the groove."""

    base_bgr: tuple[float, float, float] = (178.0, 203.0, 228.0)
    vascular: float = 0.06  # strength of the pink tint patches
    sutures: tuple[Suture, ...] = ()

    @classmethod
    def random_bone(cls, rng: np.random.Generator, path_radius_mm: float) -> BoneLook:  # type: ignore[override]
        v = rng.uniform(200, 235)
        base = (v - rng.uniform(38, 55), v - rng.uniform(15, 28), v)  # ivory, warm
        dim = rng.uniform(0.5, 0.62)
        see = (base[0] * dim * 0.85, base[1] * dim * 0.7, base[2] * dim * 1.15)  # dura: pink-red
        return cls(
            base_bgr=tuple(float(min(c, 250.0)) for c in base),  # type: ignore[arg-type]
            mottle=float(rng.uniform(0.03, 0.07)),
            grain=float(rng.uniform(0.04, 0.07)),  # porous: finer and stronger than shell
            pores_per_mm2=float(rng.uniform(25.0, 50.0)),
            speckles_per_mm2=0.0,
            see_through_bgr=see,  # type: ignore[arg-type]
            see_through_strength=float(rng.uniform(0.8, 0.92)),
            dust=float(rng.uniform(0.1, 0.5)),
            vascular=float(rng.uniform(0.04, 0.09)),
            sutures=random_sutures(rng, path_radius_mm),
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

    @classmethod
    def of_geometry(
        cls, radius_minor_mm: float, radius_major_mm: float, slope: tuple[float, float]
    ) -> EggSurface:
        """The sphere that matches a specimen's surface at the window: the mean curvature's
        radius, its apex where the surface's slope at the origin points (z = -|p - a|^2 / 2R
        has gradient a / R at the origin)."""
        r = 2.0 / (1.0 / radius_minor_mm + 1.0 / radius_major_mm)
        return cls(float(r), (float(r * slope[0]), float(r * slope[1])))

    def normals(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Unit normals (..., 3) at task-plane points."""
        dx = x - self.apex_mm[0]
        dy = y - self.apex_mm[1]
        r2 = np.minimum(dx * dx + dy * dy, (0.97 * self.radius_mm) ** 2)
        nz = np.sqrt(self.radius_mm**2 - r2)
        n = np.stack([dx, dy, nz], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)
