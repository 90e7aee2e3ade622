"""One specimen (an egg or a mouse skull): the bone's geometry and material, drawn from a seed.

The names are the egg's (the first specimen); the profile (sim_devices/profiles/*.toml) gives
the ranges. Task frame: mm, z up, origin at the drilling circle's centre on the surface *as
estimated*, so the true surface sits ``surface_offset_mm`` off it. The outer surface is a tilted
elliptic paraboloid (an egg's side, principal radii ~21 mm across and ~30 mm along; a mouse's
parietal dome, ~5-10 mm), which puts the path 0.3-0.6 mm below the centre on an egg. Thickness
around the path is a smooth harmonic function (plus, on a skull, a suture's ridge where the
suture line crosses the path) kept inside the population's [min, max].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_devices.params import RING_BINS, EggPopulation


@dataclass(frozen=True)
class Flaw:
    """A latent flaw: opens into a crack once drilling thrust and groove depth are high enough."""

    angle_rad: float
    force_n: float
    completion: float
    drop_mm: float
    arc_rad: float


@dataclass(frozen=True)
class Suture:
    """A straight suture line n . (x, y) = offset_mm, n = (cos angle, sin angle), along which
    the bone is thicker by ridge_mm (a Gaussian across the line, full width width_mm)."""

    angle_rad: float
    offset_mm: float
    ridge_mm: float
    width_mm: float


@dataclass(frozen=True)
class EggParams:
    seed: int
    thickness_mean_mm: float
    thickness_harmonics: tuple[tuple[float, float], ...]  # (amplitude mm, phase rad), k = 1..
    radius_minor_mm: float
    radius_major_mm: float
    axis_rad: float  # direction of the minor radius in the task plane
    slope_x: float
    slope_y: float
    surface_offset_mm: float
    membrane_heave_n_mm: float
    membrane_tilt_ratio: float
    clamp_n_mm: float
    cut_coeff_scale: float
    breakthrough_mm: float
    strength_mpa: float
    flaw: Flaw | None
    suture: Suture | None = None
    surround_n_mm: float = 0.0  # bending of the bone around the window (0: rigid)

    @classmethod
    def draw(
        cls, seed: int, pop: EggPopulation | None = None, *, flaw: bool | None = None
    ) -> EggParams:
        """A random specimen; ``flaw`` forces (True) or forbids (False) a latent flaw.

        The draws of the egg's original fields come first and in their original order, so an
        egg of a given seed is the same as before the skull's fields existed."""
        pop = pop or EggPopulation()
        rng = np.random.default_rng([seed, 0xE66])

        def u(r: tuple[float, float]) -> float:
            return float(rng.uniform(*r))

        tmean = u(pop.thickness_mean_mm)
        harmonics = tuple(
            (float(rng.uniform(*pop.thickness_harmonic_mm) / k), float(rng.uniform(0, 2 * math.pi)))
            for k in range(1, pop.thickness_harmonics + 1)
        )
        tilt = math.radians(u(pop.tilt_deg))
        tilt_dir = float(rng.uniform(0, 2 * math.pi))
        has_flaw = bool(rng.uniform() < pop.flaw_probability) if flaw is None else flaw
        flaw_obj = None
        # Draw the flaw's numbers whether or not it exists, so the rest of the egg is the same.
        f = Flaw(
            angle_rad=float(rng.uniform(0, 2 * math.pi)),
            force_n=u(pop.flaw_force_n),
            completion=u(pop.flaw_completion),
            drop_mm=u(pop.crack_drop_mm),
            arc_rad=math.radians(u(pop.crack_arc_deg)),
        )
        if has_flaw:
            flaw_obj = f
        kw = dict(
            seed=seed,
            thickness_mean_mm=tmean,
            thickness_harmonics=harmonics,
            radius_minor_mm=u(pop.curvature_radius_minor_mm),
            radius_major_mm=u(pop.curvature_radius_major_mm),
            axis_rad=float(rng.uniform(0, math.pi)),
            slope_x=math.tan(tilt) * math.cos(tilt_dir),
            slope_y=math.tan(tilt) * math.sin(tilt_dir),
            surface_offset_mm=float(rng.normal(0.0, pop.surface_offset_sd_mm)),
            membrane_heave_n_mm=u(pop.membrane_heave_n_mm),
            membrane_tilt_ratio=u(pop.membrane_tilt_ratio),
            clamp_n_mm=u(pop.clamp_n_mm),
            cut_coeff_scale=u(pop.cut_coeff_scale),
            breakthrough_mm=u(pop.breakthrough_mm),
            strength_mpa=u(pop.strength_mpa),
            flaw=flaw_obj,
        )
        # The skull's fields, drawn after all of the egg's.
        has_suture = bool(rng.uniform() < pop.suture_probability)
        suture = Suture(
            angle_rad=float(rng.uniform(0, math.pi)),
            offset_mm=u(pop.suture_offset_mm) * (1.0 if rng.uniform() < 0.5 else -1.0),
            ridge_mm=u(pop.suture_ridge_mm),
            width_mm=u(pop.suture_width_mm),
        )
        surround = u(pop.surround_n_mm)
        return cls(
            **kw,  # type: ignore[arg-type]
            suture=suture if has_suture and suture.ridge_mm > 0 else None,
            surround_n_mm=surround,
        )


class EggGeometry:
    """Surface height and thickness of one specimen (static; drilling state lives in Groove),
    around the drilling circle of ``path_radius_mm`` (the profile's ``specimen.path_radius_mm``)."""

    def __init__(
        self, params: EggParams, pop: EggPopulation | None = None, *, path_radius_mm: float
    ) -> None:
        pop = pop or EggPopulation()
        self.params = params
        self.path_radius_mm = path_radius_mm
        self.bin_angles = (np.arange(RING_BINS) + 0.5) * (2 * math.pi / RING_BINS)
        t = np.full(RING_BINS, params.thickness_mean_mm)
        for k, (amp, phase) in enumerate(params.thickness_harmonics, start=1):
            t += amp * np.cos(k * self.bin_angles + phase)
        if params.suture is not None:
            # Distance of each path point from the suture line; a Gaussian ridge across it.
            su = params.suture
            dist = path_radius_mm * np.cos(self.bin_angles - su.angle_rad) - su.offset_mm
            sd = su.width_mm / 2.355  # full width at half maximum -> sd
            t += su.ridge_mm * np.exp(-0.5 * (dist / sd) ** 2)
        # Keep the smooth profile inside the stated band by squeezing it about its mean.
        lo, hi = pop.thickness_min_mm, pop.thickness_max_mm
        mean = float(t.mean())
        span = max(float(t.max()) - mean, mean - float(t.min()), 1e-9)
        room = min(hi - mean, mean - lo)
        if span > room:
            t = mean + (t - mean) * (room / span)
        self.thickness_mm = np.clip(t, lo, hi)
        p = params
        c, s = math.cos(p.axis_rad), math.sin(p.axis_rad)
        # Quadratic form of the curvature in task x, y.
        self._qxx = c * c / p.radius_minor_mm + s * s / p.radius_major_mm
        self._qyy = s * s / p.radius_minor_mm + c * c / p.radius_major_mm
        self._qxy = c * s * (1 / p.radius_minor_mm - 1 / p.radius_major_mm)

    def surface_z(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | float:
        """Outer surface height (mm) of the undeformed, undrilled shell."""
        p = self.params
        return (
            p.surface_offset_mm
            + p.slope_x * x
            + p.slope_y * y
            - 0.5 * (self._qxx * x * x + 2 * self._qxy * x * y + self._qyy * y * y)
        )

    def surface_gradient(self, x: float, y: float) -> tuple[float, float]:
        """(dz/dx, dz/dy) of the outer surface at (x, y)."""
        p = self.params
        return (
            p.slope_x - (self._qxx * x + self._qxy * y),
            p.slope_y - (self._qxy * x + self._qyy * y),
        )

    def surface_z_scalar(self, x: float, y: float) -> float:
        return float(self.surface_z(x, y))

    def thickness_at_angle(self, theta: float) -> float:
        i = int((theta % (2 * math.pi)) / (2 * math.pi) * RING_BINS) % RING_BINS
        return float(self.thickness_mm[i])
