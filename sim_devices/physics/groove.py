"""The groove: drilled depth on a (angle x radial offset) grid around the path (its radius is
the specimen's, ``specimen.path_radius_mm``).

``depth[i, j]`` is how far below the undrilled outer surface the floor lies at bin i (angle) and
radial offset ``u[j]`` from the path (mm). Bone exists at a cell between ``depth`` and the local
thickness; a depth beyond the thickness is a cut into the membrane. Per bin we also keep whether
its ligament has fractured (crack, overload, breakthrough) and whether its top has cracked so it
only hinges. Nothing here knows about forces; drilling.py and flap.py do.
"""

from __future__ import annotations

import math

import numpy as np

from sim_devices.params import RING_BINS
from sim_devices.physics.egg import EggGeometry

RADIAL_STEP_MM = 0.04
RADIAL_HALF_WIDTH_MM = 0.6  # the grid covers the path +- this


def remaining_bone(thickness: np.ndarray, floor: np.ndarray, fractured: np.ndarray) -> np.ndarray:
    """Bone left across the groove per bin (mm); 0 where cut through or fractured."""
    h = np.maximum(thickness - floor, 0.0)
    h[fractured] = 0.0
    return h


def completion_of(floor: np.ndarray, thickness: np.ndarray) -> np.ndarray:
    """Drilled fraction of the local thickness per bin, 0..1."""
    return np.minimum(floor / thickness, 1.0)


class Groove:
    def __init__(self, geometry: EggGeometry) -> None:
        self.geometry = geometry
        self.r = geometry.path_radius_mm
        n_rad = round(2 * RADIAL_HALF_WIDTH_MM / RADIAL_STEP_MM) + 1
        self.u = np.linspace(-RADIAL_HALF_WIDTH_MM, RADIAL_HALF_WIDTH_MM, n_rad)
        self.dtheta = 2 * math.pi / RING_BINS
        ang = geometry.bin_angles
        rad = self.r + self.u
        self.cell_x = np.cos(ang)[:, None] * rad[None, :]
        self.cell_y = np.sin(ang)[:, None] * rad[None, :]
        self.cell_surface_z = np.asarray(geometry.surface_z(self.cell_x, self.cell_y))
        # Plan area of a cell (mm^2), at the path radius.
        self.cell_area = self.r * self.dtheta * RADIAL_STEP_MM
        self.thickness = geometry.thickness_mm
        self.depth = np.zeros((RING_BINS, n_rad))
        self.floor = np.zeros(RING_BINS)  # deepest cut per bin (max over radial cells)
        self.fractured = np.zeros(RING_BINS, dtype=bool)
        self.hinged = np.zeros(RING_BINS, dtype=bool)
        self.membrane_cut = np.zeros(RING_BINS)  # deepest cut past the inner surface, mm
        self.version = 0  # bumped whenever the drilled depth changes
        self.structure_version = 0  # bumped when ligaments fracture or hinge (or on presets)

    # --- state queries -------------------------------------------------------------------
    def remaining(self) -> np.ndarray:
        """Bone left across the groove per bin (mm); 0 where cut through or fractured."""
        return remaining_bone(self.thickness, self.floor, self.fractured)

    def completion(self) -> np.ndarray:
        """Drilled fraction of the local thickness per bin, 0..1."""
        return completion_of(self.floor, self.thickness)

    def profile_at(self, bins: np.ndarray) -> np.ndarray:
        return self.depth[bins]

    # --- state changes --------------------------------------------------------------------
    def set_centreline_depth(self, centre_depth: np.ndarray, burr_radius_mm: float) -> None:
        """Pre-drilled state: a ball-shaped groove whose deepest point per bin is given (mm)."""
        u = self.u[None, :]
        sag = burr_radius_mm - np.sqrt(np.maximum(burr_radius_mm**2 - u * u, 0.0))
        prof = centre_depth[:, None] - sag
        prof[:, np.abs(self.u) >= burr_radius_mm] = 0.0
        self.depth = np.maximum(prof, 0.0)
        self.refresh_floor()
        self.membrane_cut = np.maximum(self.floor - self.thickness, 0.0)
        self.structure_version += 1

    def refresh_floor(self, bins: np.ndarray | None = None) -> None:
        if bins is None:
            self.floor = self.depth.max(axis=1)
        else:
            self.floor[bins] = self.depth[bins].max(axis=1)
        self.version += 1

    def fracture(self, bins: np.ndarray) -> None:
        self.fractured[bins] = True
        self.structure_version += 1

    def hinge(self, bins: np.ndarray) -> None:
        self.hinged[bins] = True
        self.structure_version += 1

    def bins_near(self, theta: float, half_angle: float) -> np.ndarray:
        n = math.ceil(half_angle / self.dtheta)
        centre = int((theta % (2 * math.pi)) / self.dtheta)
        return (centre + np.arange(-n, n + 1)) % RING_BINS
