"""Contact between the burr and the specimen (egg or skull): drilling removal, flex and the
contact force.

The burr is a ball of radius R (0.25 mm) whose lowest point is the arm's tip. At each physics
step, on the groove cells under the ball:

* interference a_p = (depth of the ball's surface below the undrilled surface) - (groove depth);
  bone is available down to the local thickness, cap_p = t - depth.
* The egg yields to the burr by w (mm): the clamp and load cell, the thin floor under the burr
  (k_floor = kappa * h^3, h = bone left under the contact, so thin residual bone bends away), the
  flap side (share phi of the load, through the flap model's compliance) and the shell side.
  F = k_eff * w, 1/k_eff = 1/k_clamp + 1/k_floor + phi^2 c_flap + (1 - phi)^2 / k_shell.
* Removal follows a Preston law: bone volume removed per second = c_cut * s * F (s = spindle
  speed fraction, c_cut per egg). The step solves V(w) = c_cut * s * k_eff * w * dt exactly,
  where V(w) is the bone above the ball raised by w, then cuts the cells down to the raised ball.
  A moving burr therefore leaves a residual w each pass (larger for fast feed, thin floor, soft
  egg); later passes at the same depth remove it geometrically, which is why Repeat Drilling
  works.
* Slivers of bone thinner than h_bt (0.025-0.040 mm, per egg) that the spinning burr touches
  crumble through. Cuts deeper than the inner surface go into the membrane (recorded).

With the spindle stopped the same equation gives rigid contact (V(w) = 0: w = max interference),
which is how palpation presses the flap. Off the groove grid the ball touches the undrilled
surface at its lowest point (flap or outer shell); spinning there is recorded as off-path cutting
but not modelled as removal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_devices.params import RING_BINS, DrillConfig
from sim_devices.physics.egg import EggGeometry, EggParams
from sim_devices.physics.flap import FlapModel
from sim_devices.physics.groove import Groove

REGION_NONE = 0
REGION_FLAP = 1
REGION_GROOVE = 2
REGION_SHELL = 3


@dataclass
class ContactResult:
    force_n: float = 0.0  # vertical contact force on the egg, + pressing
    region: int = REGION_NONE
    flap_load_n: float = 0.0  # share of the force carried by the flap
    flap_share: float = 0.0  # phi: flap_load_n = phi * force_n
    series_mm_n: float = 0.0  # compliance in series with the flap (clamp, floor, shell)
    flap_x: float = 0.0
    flap_y: float = 0.0
    cutting: bool = False
    removed_mm3: float = 0.0
    yield_mm: float = 0.0  # how far the egg gave way under the burr


class DrillContact:
    def __init__(
        self,
        geometry: EggGeometry,
        groove: Groove,
        flap: FlapModel,
        params: EggParams,
        cfg: DrillConfig,
    ) -> None:
        self.geo = geometry
        self.groove = groove
        self.flap = flap
        self.params = params
        self.cfg = cfg
        self.R = cfg.burr_radius_mm
        self.cut_coeff = cfg.cut_coeff_mm3_per_ns * params.cut_coeff_scale
        self._w_prev = 0.0
        self.off_path_cut_s = 0.0
        self.surface_max_z = (
            float(max(np.max(groove.cell_surface_z), geometry.surface_z_scalar(0.0, 0.0)))
            + abs(params.slope_x) * 5
            + abs(params.slope_y) * 5
        )
        half = groove.u[-1]
        self._u_lo, self._u_hi = groove.u[0], half
        # The radial grid as Python floats: numpy scalars are slow in per-step arithmetic.
        self._u0 = float(groove.u[0])
        self._du = float(groove.u[1] - groove.u[0])
        self._n_u = len(groove.u)

    # ------------------------------------------------------------------------------------
    def step(self, tip: tuple[float, float, float], spindle: float, dt: float) -> ContactResult:
        x, y, z = tip
        if z > self.surface_max_z + 0.01:
            self._w_prev = 0.0
            return ContactResult()
        rho = math.hypot(x, y)
        u_c = rho - self.groove.r
        if u_c - self.R >= self._u_lo and u_c + self.R <= self._u_hi:
            return self._groove_contact(x, y, z, rho, u_c, spindle, dt)
        # Off the grid: the undrilled flap or outer shell under the ball's lowest point.
        region = REGION_FLAP if u_c < 0 else REGION_SHELL
        zs = self.geo.surface_z_scalar(x, y)
        if region == REGION_FLAP:
            q = self.flap.q_set
            zs -= q[0] + q[1] * x + q[2] * y
        pen = zs - z
        if pen <= 0:
            self._w_prev = 0.0
            return ContactResult()
        c = 1.0 / self.params.clamp_n_mm + 1.0 / self.cfg.shell_k_n_mm
        if region == REGION_FLAP:
            c += self.flap.compliance_at(x, y)
        f = pen / c
        if spindle > 0.5:
            self.off_path_cut_s += dt
        res = ContactResult(force_n=f, region=region, yield_mm=pen)
        if region == REGION_FLAP:
            res.flap_load_n, res.flap_x, res.flap_y = f, x, y
            res.flap_share = 1.0
            res.series_mm_n = 1.0 / self.params.clamp_n_mm + 1.0 / self.cfg.shell_k_n_mm
        return res

    # ------------------------------------------------------------------------------------
    def _groove_contact(
        self, x: float, y: float, z: float, rho: float, u_c: float, spindle: float, dt: float
    ) -> ContactResult:
        g = self.groove
        R = self.R
        theta = math.atan2(y, x)
        half_ang = R / max(rho - R, 0.5)
        n = int(half_ang / g.dtheta) + 1
        i_c = int((theta % (2 * math.pi)) / g.dtheta)
        bins: np.ndarray | slice
        if i_c - n >= 0 and i_c + n + 1 <= RING_BINS:
            bins = slice(i_c - n, i_c + n + 1)  # views, no copies (the common case)
        else:
            bins = np.arange(i_c - n, i_c + n + 1) % RING_BINS
        j0 = max(math.floor((u_c - R - self._u0) / self._du), 0)
        j1 = min(math.ceil((u_c + R - self._u0) / self._du) + 1, self._n_u)
        dx = g.cell_x[bins, j0:j1] - x
        dy = g.cell_y[bins, j0:j1] - y
        sq = R * R - (dx * dx + dy * dy)  # > 0 under the ball
        inside = sq > 0
        if not inside.any():
            return ContactResult()
        # Depth of the ball's surface below the undrilled surface; far above it outside the ball.
        ball_depth = np.where(
            inside, g.cell_surface_z[bins, j0:j1] - (z + R) + np.sqrt(np.abs(sq)), -10.0
        )
        depth = g.depth[bins, j0:j1]
        a = ball_depth - depth
        t_cells = g.thickness[bins][:, None]
        cap = t_cells - depth  # bone below the floor (<= 0: cut through)
        pos = a > 0
        has_bone = cap > 0
        if spindle > 0.5:
            # Slivers of bone thinner than h_bt that the spinning burr touches crumble through.
            thin = pos & has_bone & (cap < self.params.breakthrough_mm)
            if thin.any():
                depth = np.where(thin, t_cells, depth)
                g.depth[bins, j0:j1] = depth
                g.refresh_floor(bins)
                a = ball_depth - depth
                cap = t_cells - depth
                pos = a > 0
                has_bone = cap > 0
        # Only bone under the ball's lower part resists vertically; the walls it grazes with its
        # sides push sideways (in-plane, stiff) and are simply cut.
        bone = pos & has_bone & (sq > 0.5 * R * R)
        if not bone.any():
            # Only membrane (or air) under the ball: no resistance, but a spinning burr cuts.
            if spindle > 0.1:
                self._cut(bins, j0, j1, ball_depth, depth, 0.0)
            self._w_prev = 0.0
            return ContactResult(region=REGION_GROOVE)
        a_bone = np.where(bone, a, -1.0)
        k_max = int(a_bone.argmax())
        w_rigid = float(a_bone.flat[k_max])
        h_floor = float(cap.flat[k_max])  # bone under the deepest contact: what bends away
        # Load share of the flap: all of it inside the groove's inner edge, none outside it.
        phi = min(max(0.5 - u_c / self.flap.L, 0.0), 1.0)
        k_floor = min(self.cfg.floor_kappa_n_per_mm4 * h_floor**3, self.cfg.floor_k_max_n_mm)
        k_floor = max(k_floor, 1e-6)
        a_fl = self.flap.radius
        fx, fy = a_fl * math.cos(theta), a_fl * math.sin(theta)
        c_other = (
            1.0 / self.params.clamp_n_mm + 1.0 / k_floor + (1 - phi) ** 2 / self.cfg.shell_k_n_mm
        )
        c = c_other
        if phi > 0:
            c += phi * phi * self.flap.compliance_at(fx, fy)
        k_eff = 1.0 / c
        cc = self.cut_coeff * spindle * k_eff * dt / g.cell_area  # per cell-area units
        if cc <= 0:
            w = w_rigid
        else:
            w = self._solve_yield(a, np.where(bone, cap, 0.0), cc, w_rigid)
        force = k_eff * w
        removed = 0.0
        if spindle > 0.1:
            removed = self._cut(bins, j0, j1, ball_depth, depth, w)
        self._w_prev = w
        return ContactResult(
            force_n=force,
            region=REGION_GROOVE,
            flap_load_n=phi * force,
            flap_share=phi,
            series_mm_n=c_other,
            flap_x=fx,
            flap_y=fy,
            cutting=removed > 0,
            removed_mm3=removed,
            yield_mm=w,
        )

    def _solve_yield(self, a: np.ndarray, cap: np.ndarray, cc: float, w_hi: float) -> float:
        """The w in [0, w_hi] with V(w) = sum(clip(a - w, 0, cap)) = cc * w, exactly.

        V(w) = P(w; a) - P(w; a - cap) with P(w; x) = sum((x - w)+), piecewise linear with its
        kinks at a and a - cap; P at many w at once is a searchsorted into the sorted x and its
        suffix sums. g(w) = V(w) - cc w is decreasing, g(0) >= 0 >= g(w_hi): find the kink
        interval where g changes sign and solve the linear piece there.
        """
        keep = (a > 0) & (cap > 0)
        ak, ck = a[keep], cap[keep]
        if ak.size == 0:
            return 0.0
        x2 = ak - ck
        if x2.max() <= 0.0:
            # The ball reaches past no cell's bone (the usual case): V(w) = sum((a - w)+), and
            # the root of this water-filling problem is max_k S_k / (k + cc) over the k largest.
            top = np.sort(ak)[::-1]
            best = (top.cumsum() / (np.arange(1, top.size + 1) + cc)).max()
            return float(min(best, w_hi))
        x1 = np.sort(ak)
        x2 = np.sort(x2)
        n = x1.size
        s1 = np.concatenate([np.cumsum(x1[::-1])[::-1], [0.0]])
        s2 = np.concatenate([np.cumsum(x2[::-1])[::-1], [0.0]])
        b = np.unique(np.clip(np.concatenate([x1, x2, [0.0, w_hi]]), 0.0, w_hi))
        k1 = np.searchsorted(x1, b, side="right")
        k2 = np.searchsorted(x2, b, side="right")
        g = (s1[k1] - b * (n - k1)) - (s2[k2] - b * (n - k2)) - cc * b
        idx = int(np.argmax(g <= 0.0))
        if idx == 0:
            return float(b[0])
        w0, w1, g0, g1 = b[idx - 1], b[idx], g[idx - 1], g[idx]
        return float(w0 + (w1 - w0) * g0 / (g0 - g1)) if g0 != g1 else float(w1)

    def _cut(
        self,
        bins: np.ndarray | slice,
        j0: int,
        j1: int,
        ball_depth: np.ndarray,
        depth: np.ndarray,
        w: float,
    ) -> float:
        """Cut the cells down to the ball raised by w; returns the volume removed (mm^3)."""
        g = self.groove
        new = np.maximum(depth, ball_depth - w)
        removed = float((new - depth).sum()) * g.cell_area
        if removed <= 0:
            return 0.0
        g.depth[bins, j0:j1] = new
        g.refresh_floor(bins)
        pen = g.floor[bins] - g.thickness[bins]
        if pen.max() > 0:
            g.membrane_cut[bins] = np.maximum(g.membrane_cut[bins], pen)
        return removed
