"""A simple drilled-shell scene for vision tests and benchmarks (the World has its own egg)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sim_devices.rendering.task_grid import TaskGrid
from sim_devices.rendering.textures import shell_texture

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
