"""The PALPATION activity (Safe Palpation): one round at the strategic points; each press
descends at v_z watching FORCE (the limit) and DEFLECTION (detachable)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ards.channels import message_class
from ards.workflow.activity import Activity, ActivityError
from ards.workflow.gain_check import GainCheckActivity
from ards.workflow.machine import Event, EventKind
from ards.workflow.publishing import WorkflowMsg
from ards.workflow.strategic import StrategicPoint, strategic_points

Deflection = message_class("deflection_t")

PENDING = WorkflowMsg.RESULT_PENDING
DETACHABLE = WorkflowMsg.RESULT_DETACHABLE
NON_DETACHABLE = WorkflowMsg.RESULT_NON_DETACHABLE


@dataclass(frozen=True)
class PressResult:
    round: int
    point: StrategicPoint
    result: int  # RESULT_DETACHABLE / RESULT_NON_DETACHABLE
    force_n: float  # contact force when the press ended
    d_mean_mm: float  # latest dD when the press ended
    z_mm: float  # tip z when the press ended
    reason: str


class PalpationActivity(GainCheckActivity):
    presses: list[PressResult]

    def _palpation_round(self) -> Activity:
        p = self.cfg.palpation
        points = strategic_points(
            self.levels,
            radius_mm=self.cfg.planner.radius_mm,
            num_points=p.num_points,
            strategy=p.strategy,
            inset_mm=p.inset_mm,
            sector_offset_deg=p.sector_offset_deg,
            fixed_angles_deg=p.fixed_angles_deg,
        )
        self.palpation_results = [PENDING] * len(points)
        self._dirty = True
        for j, sp in enumerate(points):
            self.detail = (
                f"palpation round {self.state.palpation_round}: point {j + 1}/{len(points)}"
            )
            res = yield from self._press(j, sp)
            self.presses.append(res)
            self.palpation_results[j] = res.result
            self.detail = (
                f"palpation round {self.state.palpation_round} point {j + 1}: "
                f"{'detachable' if res.result == DETACHABLE else 'non-detachable'} ({res.reason})"
            )
            self._publish_workflow()
        n = sum(r == DETACHABLE for r in self.palpation_results)
        return Event(EventKind.PALPATION_DONE, detachable=n)

    def is_detachable(self, msg: Any) -> bool:
        return bool(
            msg.state != Deflection.STATE_INVALID
            and abs(msg.d_mean_mm) > self.cfg.palpation.depth_threshold_mm
        )

    def _press(self, j: int, sp: StrategicPoint) -> Activity:
        assert self.surface is not None
        p, m = self.cfg.palpation, self.cfg.motion
        s = self.surface.at(sp.x_mm, sp.y_mm)
        yield from self._lift_and_travel(sp.x_mm, sp.y_mm, s + p.start_above_mm, s + p.retract_mm)
        yield from self._sleep(m.settle_s)
        zero = self._still_zero(p.zero_window_s, "the press's zero", m.settle_s)
        what = f"palpation point {j + 1}"
        try:  # the resistor comes out whatever ends the descent, its own check included
            yield from self._shunt_in(zero, what)
            result, reason, f = yield from self._press_descent(j, sp, s, zero, what)
        finally:
            self._shunt_out()
        z_end = self.arm.tip[2]
        d_end = self.deflection.d_mean_mm if self.deflection is not None else math.nan
        yield from self._wait_still("palpation")
        self._pressing = None
        yield from self._move((sp.x_mm, sp.y_mm, s + p.retract_mm), m.approach_speed_mm_s)
        return PressResult(self.state.palpation_round, sp, result, f, d_end, z_end, reason)

    def _press_descent(
        self, j: int, sp: StrategicPoint, s: float, zero: float, what: str
    ) -> Activity:
        """The press from its start above the surface until a decision; returns (result,
        reason, the force at the decision)."""
        p, m = self.cfg.palpation, self.cfg.motion
        bottom_z = max(s - p.max_press_depth_mm, self.arm.floor(sp.x_mm, sp.y_mm))
        bottom = (sp.x_mm, sp.y_mm, bottom_z)
        began = self.now
        seen = self._deflection_count
        streak = 0
        self.arm.move_to(bottom, p.speed_mm_s)
        deadline = began + (s + p.start_above_mm - bottom_z) / p.speed_mm_s * 1.5 + 5.0
        self._pressing = "palpation press"
        contact: _ContactSpan | None = None  # the force's span since the first contact
        recent: deque[float] = deque(maxlen=4)  # the last forces in contact, for a fall
        while True:
            f = self.force_n - zero
            if contact is None:
                if abs(f) >= self.cfg.touch_off.contact_force_n:
                    contact = _ContactSpan(self.arm.tip_now()[2])
                else:
                    self._check_air_drift(what)
                    self._check_gain_in_air(f, what)
            if contact is not None:
                contact.add(abs(f))
                self._check_force_follows(contact, j)
                if (
                    self.shunt.commanded_in
                    and recent
                    and max(recent) - f > self.cfg.safety.gain_drop_n
                ):
                    # A crack, or the gain fell: stop, and let the resistor tell them apart.
                    self.arm.stop()
                    paused = self.now
                    yield from self._reverify_gain(what)
                    recent.clear()
                    deadline += self.now - paused
                    self.arm.move_to(bottom, p.speed_mm_s)
                    continue
                recent.append(f)
            # The limit is judged on the force the arm will have reached by the time it stops:
            # this sample plus its rise over the stop lead (the arm's latency and one step).
            rise = max(self._force_slope(0.04) * math.copysign(1.0, f), 0.0) * p.stop_lead_s
            if abs(f) + rise >= p.force_limit_n:
                self.arm.stop()  # on this FORCE sample
                result, reason = NON_DETACHABLE, f"force limit: {f:+.3f} N (+{rise:.3f} N rising)"
                break
            d = self.deflection
            if self._deflection_count != seen and d is not None:
                seen = self._deflection_count
                if d.utime_frame >= int(began * 1e6):
                    streak = streak + 1 if self.is_detachable(d) else 0
                    if streak >= p.detachable_frames:
                        self.arm.stop()
                        result, reason = DETACHABLE, f"dD {d.d_mean_mm:+.3f} mm at {f:+.3f} N"
                        break
            if self.arm.arrived(bottom, m.position_tol_mm):
                result, reason = NON_DETACHABLE, "press floor reached without deflection"
                break
            if self.now > deadline:
                raise ActivityError(f"palpation point {j + 1}: press did not end in time")
            yield
        return result, reason, f

    def _check_force_follows(self, contact: _ContactSpan, j: int) -> None:
        """Past the first contact the force must move with the tip's advance: its span since
        then (of an 8-sample mean, so the noise does not fill it) must reach at least
        ``held_stiffness_ratio`` of the shell's stiffness measured at touch-off times the
        advance. A held reading whose noise hides it from the stuck-code check stays within a
        few mN; a flap rises with the tip, a cracking bridge drops the force (both span more)."""
        p = self.cfg.palpation
        if not self.touch_stiffness or p.held_stiffness_ratio <= 0:
            return
        advance = contact.z - self.arm.tip_now()[2]
        if advance < p.held_min_advance_mm:
            return
        k_min = p.held_stiffness_ratio * float(np.median(self.touch_stiffness))
        if contact.span < k_min * advance:
            raise ActivityError(
                f"palpation point {j + 1}: the force moved {contact.span * 1e3:.1f} mN over "
                f"{advance * 1e3:.0f} um past contact, less than {k_min:.3f} N/mm allows "
                "(force-follows-travel check: a held reading?)"
            )


class _ContactSpan:
    """The range of a press's force (an 8-sample running mean) since its first contact."""

    def __init__(self, z: float) -> None:
        self.z = z  # the tip's z at the first contact
        self._recent: deque[float] = deque(maxlen=8)
        self.lo = math.inf
        self.hi = -math.inf

    def add(self, f: float) -> None:
        self._recent.append(f)
        if len(self._recent) == self._recent.maxlen:
            m = sum(self._recent) / len(self._recent)
            self.lo, self.hi = min(self.lo, m), max(self.hi, m)

    @property
    def span(self) -> float:
        return self.hi - self.lo if self.hi >= self.lo else 0.0
