"""Flap mechanics that emerge from the material left in the groove.

The flap (the disc inside the groove, radius a = r - L/2) is a rigid plate with three degrees of
freedom q = (w0, ax, ay): its downward deflection is w(x, y) = w0 + ax*x + ay*y relative to the
shell outside. It is held by

* the membrane and egg contents underneath: heave stiffness K_h (egg-dependent, 1.2-2.4 N/mm)
  and tilt stiffness rho * K_h * a^2 / 4 (a Winkler foundation scaled by rho = 1.0-1.5);
* on a skull, the bone around the window bends under a press: a stiffness K_s (heave; tilt
  rho * K_s * a^2 / 4) in series with the ligaments, so an attached flap deflects measurably
  (K_s = 0: rigid, the egg);
* every bin whose ligament still has bone (remaining thickness h > 0, not fractured): a short
  beam of span L = 0.5 mm (the groove width) and width b = r * dtheta, clamped at the shell and
  guided at the flap: vertical stiffness kv = E b h^3 / L^3; bending stiffness about the path's
  tangent kr = E b h^3 / (3 L) until its top cracks (then it only hinges, kr = 0).

Failure, checked under every load and cascaded until nothing more fails:
* a ligament fractures when its vertical load exceeds F_max = sigma_f b h^2 / (3 L);
* its top cracks (it becomes a hinge) when its rotation exceeds theta_y = sigma_f L / (2 E h).

So a cut-through flap rests on the membrane (or dura) alone (an egg's: 0.12 mm mean deflection
at 0.14-0.29 N); many bridges make it stiff (force limit first); one bridge makes it hinge
about that bridge; thin bridges snap under palpation or tweezers (forcible removal).
"""

from __future__ import annotations

import math

import numpy as np

from sim_devices.params import RING_BINS, FlapConfig
from sim_devices.physics.egg import EggParams
from sim_devices.physics.groove import Groove


class FlapModel:
    def __init__(
        self,
        groove: Groove,
        config: FlapConfig,
        heave_n_mm: float,
        tilt_ratio: float,
        strength_mpa: float,
        surround_n_mm: float = 0.0,
    ) -> None:
        self.groove = groove
        self.cfg = config
        self.L = config.ligament_length_mm
        self.radius = groove.r - self.L / 2
        self.k_heave = heave_n_mm
        self.k_tilt = tilt_ratio * heave_n_mm * self.radius**2 / 4
        # The surround's stiffness (heave, tilt, tilt) in series with the ligaments; None: rigid.
        self._k_sur = (
            np.diag([surround_n_mm, *(2 * [tilt_ratio * surround_n_mm * self.radius**2 / 4])])
            if surround_n_mm > 0
            else None
        )
        self._lig_share = np.eye(3)  # ligament deformation = this @ flap displacement
        self.E = config.young_mpa
        self.sigma = strength_mpa
        ang = groove.geometry.bin_angles
        self.c = np.cos(ang)
        self.s = np.sin(ang)
        self.x = groove.r * self.c
        self.y = groove.r * self.s
        self.b = groove.r * 2 * math.pi / RING_BINS
        self.q_set = np.zeros(3)  # permanent displacement left by cracks
        self._version = (-1, -1)
        self._h_max = 0.0
        self._kinv = np.eye(3)
        self._kv = np.zeros(RING_BINS)
        self._kr = np.zeros(RING_BINS)
        self._h = np.zeros(RING_BINS)

    # --- stiffness ------------------------------------------------------------------------
    def _rebuild(self) -> None:
        g = self.groove
        h = g.remaining()
        self._h = h
        h3 = h * h * h
        self._kv = self.E * self.b * h3 / self.L**3
        self._kr = np.where(g.hinged, 0.0, self.E * self.b * h3 / (3 * self.L))
        kv, kr, x, y, c, s = self._kv, self._kr, self.x, self.y, self.c, self.s
        kvx, kvy = kv @ x, kv @ y
        k_lig = np.array(
            [
                [kv.sum(), kvx, kvy],
                [kvx, kv @ (x * x) + kr @ (c * c), kv @ (x * y) + kr @ (c * s)],
                [kvy, kv @ (x * y) + kr @ (c * s), kv @ (y * y) + kr @ (s * s)],
            ]
        )
        if self._k_sur is not None:
            # Ligaments (K_l) in series with the surround (K_s): the surround moves by
            # p = (K_l + K_s)^-1 K_l q, the ligaments deform by q - p = (K_l + K_s)^-1 K_s q, and
            # the flap feels K_s - K_s (K_l + K_s)^-1 K_s (well defined when K_l is singular).
            ks = self._k_sur
            solve = np.linalg.solve(k_lig + ks, ks)
            self._lig_share = solve
            k_lig = ks - ks @ solve
        k = k_lig + np.diag([self.k_heave, self.k_tilt, self.k_tilt])
        self._kinv = np.linalg.inv(k)
        self._h_max = float(h.max())
        self._version = (g.version, g.structure_version)

    @classmethod
    def of(cls, groove: Groove, config: FlapConfig, params: EggParams) -> FlapModel:
        """The flap of this specimen (the world's and the scorer's tweezer test's)."""
        return cls(
            groove,
            config,
            params.membrane_heave_n_mm,
            params.membrane_tilt_ratio,
            params.strength_mpa,
            params.surround_n_mm,
        )

    # While drilling, the depth changes every step but the stiffness it implies changes slowly:
    # rebuild after REBUILD_EVERY depth changes (~0.1 s of cutting), or at once when ligaments
    # failed or a preset changed the groove.
    REBUILD_EVERY = 10

    def kinv(self) -> np.ndarray:
        g = self.groove
        if self._version[1] != g.structure_version or g.version - self._version[0] >= (
            self.REBUILD_EVERY
        ):
            self._rebuild()
        return self._kinv

    def refresh(self) -> None:
        """Rebuild the stiffness from the groove now (before reading ground truth)."""
        self._rebuild()

    def compliance_at(self, px: float, py: float) -> float:
        """Vertical compliance of the flap (mm/N) for a point load at (px, py)."""
        k = self.kinv()  # symmetric: v^T K^-1 v with v = (1, px, py), in scalars (hot path)
        return float(
            k[0, 0]
            + 2 * (k[0, 1] * px + k[0, 2] * py)
            + k[1, 1] * px * px
            + 2 * k[1, 2] * px * py
            + k[2, 2] * py * py
        )

    def is_free(self) -> bool:
        return not bool(np.any(self.groove.remaining() > 0.0))

    # --- loads ----------------------------------------------------------------------------
    def displacement(self, load_n: float, px: float, py: float) -> np.ndarray:
        """q = (w0, ax, ay) under a point load, including the crack set; no failure check."""
        return self.q_set + self.kinv() @ np.array([load_n, load_n * px, load_n * py])

    def load(
        self,
        load_n: float,
        px: float,
        py: float,
        *,
        phi: float = 1.0,
        c_other: float | None = None,
        max_rounds: int = 64,
    ) -> tuple[np.ndarray, int, float]:
        """Apply the contact force ``load_n`` (the flap carries ``phi`` of it at (px, py)) and let
        overloaded ligaments fail, cascading; returns (q, failures, contact force after).

        With ``c_other`` (the compliance in series with the flap, mm/N) the load is displacement
        controlled, as a position-controlled tip is: when ligaments fail the flap softens and the
        force drops to tip displacement / new total compliance. Without it the force is held.
        """
        failures = 0
        force = load_n
        q = self.displacement(phi * force, px, py)
        if abs(load_n) < 1e-6:
            return q, 0, force
        v = np.array([1.0, px, py])
        delta = None
        if c_other is not None:
            delta = force * (c_other + phi * phi * float(v @ self.kinv() @ v))
        for _ in range(max_rounds):
            self.kinv()  # refresh _kv/_kr/_h if the groove changed
            dq = self._lig_share @ (q - self.q_set)  # what the ligaments carry
            if self._cannot_fail(dq):
                break
            live = self._h > 0.0
            w = dq[0] + dq[1] * self.x + dq[2] * self.y
            theta = dq[1] * self.c + dq[2] * self.s
            h = np.where(live, self._h, 1.0)
            f_max = self.sigma * self.b * h * h / (3 * self.L)
            broken = live & (self._kv * np.abs(w) > f_max)
            theta_y = self.sigma * self.L / (2 * self.E * h)
            cracked = live & ~self.groove.hinged & (np.abs(theta) > theta_y)
            if not broken.any() and not cracked.any():
                break
            if broken.any():
                self.groove.fracture(np.flatnonzero(broken))
                failures += int(broken.sum())
            if cracked.any():
                self.groove.hinge(np.flatnonzero(cracked))
                failures += int(cracked.sum())
            if delta is not None and c_other is not None:
                force = delta / (c_other + phi * phi * float(v @ self.kinv() @ v))
            q = self.displacement(phi * force, px, py)
        return q, failures, force

    def _cannot_fail(self, dq: np.ndarray) -> bool:
        """A cheap bound: even the thickest ligament at the largest motion stays intact."""
        h = self._h_max
        if h <= 0:
            return True
        tilt = math.hypot(dq[1], dq[2])
        w_max = abs(dq[0]) + tilt * self.groove.r
        vertical = 3 * self.E * h * w_max / (self.sigma * self.L**2)
        rotation = tilt * 2 * self.E * h / (self.sigma * self.L)
        return vertical < 1.0 and rotation < 1.0

    def surround_displacement(self, q: np.ndarray) -> np.ndarray:
        """p = (w0, ax, ay) of the bone around the window while the flap sits at ``q``: what the
        ligaments pass on to it (zero with a rigid surround or a free flap)."""
        if self._k_sur is None:
            return np.zeros(3)
        self.kinv()  # refresh _lig_share if the groove changed
        elastic = q - self.q_set
        return elastic - self._lig_share @ elastic

    def deflection_at(self, q: np.ndarray, x: np.ndarray | float, y: np.ndarray | float):
        return q[0] + q[1] * x + q[2] * y
