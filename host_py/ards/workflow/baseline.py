"""The BASELINE activity: wait for the force and arm streams, park at the safe height, take the
vision baseline, touch off the surface, build the planner (and, if configured, rate the
specimen before drilling)."""

from __future__ import annotations

import logging
import math
from collections import deque

import numpy as np

from ards import channels
from ards.channels import message_class
from ards.drill_path import sample_points
from ards.planner import TrajectoryPlanner
from ards.workflow.activity import Activity, ActivityError
from ards.workflow.gain_check import GainCheckActivity
from ards.workflow.machine import Event, EventKind
from ards.workflow.surface import SurfaceModel, touch_off_points, touch_upper_bound

log = logging.getLogger("ards.workflow.supervisor")  # the supervisor's log, as before the split

VisionCommand = message_class("vision_command_t")
Deflection = message_class("deflection_t")


class BaselineActivity(GainCheckActivity):
    def _touch_off_floor(self, x: float, y: float) -> float:
        return self.cfg.touch_off.z_min_mm

    def _baseline(self) -> Activity:
        m, t = self.cfg.motion, self.cfg.touch_off
        self.detail = "waiting for the force and arm streams"
        yield from self._wait(
            lambda: self.safety.last_force is not None and self.arm.state is not None,
            self.cfg.safety.startup_timeout_s,
            "no FORCE samples or ARM_STATE from the devices",
        )
        self.safety.arm_watchdogs()
        conflict = self.safety.sources.live_conflict(self.now)
        if conflict:  # before the arm moves at all
            raise ActivityError(conflict)
        self.detail = "parking at the safe height"
        tx, ty, tz = self.arm.tip
        if tz < m.safe_z_mm - m.position_tol_mm:
            yield from self._move((tx, ty, m.safe_z_mm), m.approach_speed_mm_s, what="lift")
        park = (m.park_xy_mm[0], m.park_xy_mm[1], m.safe_z_mm)
        yield from self._move(park, m.travel_speed_mm_s, what="park")
        yield from self._sleep(m.settle_s + self.cfg.palpation.zero_window_s)
        self._air_zero = self._still_zero(self.cfg.palpation.zero_window_s, "the air zero")
        self._air_zero_taken = True

        self.detail = "taking the vision baseline"
        asked = self.now
        cmd = VisionCommand()
        cmd.utime = int(asked * 1e6)
        cmd.command = VisionCommand.COMMAND_CAPTURE_BASELINE
        cmd.arg = ""
        self.bus.publish(channels.VISION_COMMAND, cmd)
        yield from self._wait(
            lambda: (
                self.deflection is not None
                and self.deflection.utime_frame >= int(asked * 1e6)
                and self.deflection.state != Deflection.STATE_INVALID
            ),
            self.cfg.safety.startup_timeout_s,
            "no valid DEFLECTION after the vision baseline was requested",
        )
        self.baseline_taken = True

        r = self.cfg.planner.radius_mm
        pts = touch_off_points(t.ring_points, [r + o for o in t.ring_offsets_mm], t.centre)
        contacts: list[tuple[float, float, float]] = []
        for i, (x, y) in enumerate(pts):
            self.detail = f"touch-off {i + 1}/{len(pts)}"
            predicted = touch_upper_bound(
                contacts,
                x,
                y,
                first_ring=t.ring_points + int(t.centre),
                ring_margin_mm=t.prediction_margin_mm,
                outer_margin_mm=t.outer_margin_mm,
            )
            z = yield from self._touch(x, y, predicted)
            contacts.append((x, y, z))
        surface = SurfaceModel.fit(contacts)
        if surface.residual_rms_mm > t.max_residual_mm:
            raise ActivityError(
                f"touch-off surface fit residual {surface.residual_rms_mm:.3f} mm over "
                f"{t.max_residual_mm:.3f} mm: the surface is not what the fit assumes"
            )
        self.surface = surface
        px, py = sample_points(self.cfg.planner.radius_mm, self.cfg.planner.num_points).T
        planner = TrajectoryPlanner(self.cfg.planner, surface(px, py))
        self.planner = planner
        self.arm.floor = planner.floor_at
        self.path = None
        log.info(
            "surface from %d touches: rms residual %.4f mm, z on the circle %.3f..%.3f mm",
            len(contacts),
            surface.residual_rms_mm,
            float(planner.surface.min()),
            float(planner.surface.max()),
        )
        if not self.cfg.drilling.rate_before_drilling:
            return Event(EventKind.BASELINE_DONE)
        self.detail = "rating the specimen before drilling"
        avg = yield from self._rate(0)
        planner.seed(self.levels)
        return Event(EventKind.BASELINE_DONE, average=avg)

    def _touch(self, x: float, y: float, predicted_z: float) -> Activity:
        """Descend until contact: at ``speed_mm_s`` down to the upper bound of the surface, at
        ``contact_speed_mm_s`` below it; returns the tip z at the first contact sample. The
        shell's stiffness there (the force against the travel until the arm is still) goes to
        ``touch_stiffness``."""
        t, m = self.cfg.touch_off, self.cfg.motion
        start_z = predicted_z + t.start_above_mm
        yield from self._lift_and_travel(x, y, start_z, predicted_z + t.clearance_mm)
        yield from self._sleep(m.settle_s)
        zero = self._still_zero(
            self.cfg.palpation.zero_window_s, "the touch-off's zero", m.settle_s
        )
        what = f"touch-off at ({x:.2f}, {y:.2f}) mm"
        try:  # the resistor comes out whatever ends the descent, its own check included
            yield from self._shunt_in(zero, what)
            z = yield from self._touch_descent(x, y, start_z, predicted_z, zero, what)
        finally:
            self._shunt_out()
        yield from self._move((x, y, z + t.start_above_mm), m.approach_speed_mm_s, what="lift")
        return z

    def _touch_descent(
        self, x: float, y: float, start_z: float, predicted_z: float, zero: float, what: str
    ) -> Activity:
        """The touch-off's descent until contact and rest; returns the contact's tip z."""
        t, m = self.cfg.touch_off, self.cfg.motion
        low = max(start_z - t.max_travel_mm, t.z_min_mm)
        self.arm.move_to((x, y, low), t.speed_mm_s)
        slow = False
        deadline = self.now + (start_z - low) / t.contact_speed_mm_s * 1.5 + m.move_timeout_s
        self._pressing = "touch-off"
        recent: deque[tuple[float, float]] = deque(maxlen=8)  # (tip z, force) while descending
        while True:
            f = self.force_n - zero
            recent.append((self.arm.tip_now()[2], f))
            rise = max(self._force_slope(0.04) * math.copysign(1.0, f), 0.0) * t.stop_lead_s
            if abs(f) + rise >= t.contact_force_n:
                break
            self._check_air_drift("touch-off")
            self._check_gain_in_air(f, what)
            if not slow and self.arm.tip_now()[2] <= predicted_z:
                self.arm.move_to((x, y, low), t.contact_speed_mm_s)
                slow = True
            if self.arm.arrived((x, y, low), m.position_tol_mm) or self.now > deadline:
                raise ActivityError(
                    f"touch-off at ({x:.2f}, {y:.2f}) mm: no contact down to z = {low:.2f} mm"
                )
            yield
        self.arm.stop()
        z = self.arm.tip_now()[2]
        # The samples already in contact (5 sigma of the noise floor, ~0.01 N) and those until
        # the arm is still give the shell's stiffness.
        contact = [(zc, fc) for zc, fc in recent if abs(fc) >= 0.01]
        while not (self.arm.acknowledged() and not self.arm.state.moving):
            contact.append((self.arm.tip_now()[2], self.force_n - zero))
            if self.now > deadline:
                raise ActivityError("touch-off: the arm did not come to rest")
            yield
        contact.append((self.arm.tip[2], self.force_n - zero))
        self._pressing = None
        k = _stiffness(contact)
        if k is not None:
            self.touch_stiffness.append(k)
        return z


def _stiffness(pairs: list[tuple[float, float]]) -> float | None:
    """-dF/dz of (tip z, force) pairs by least squares, N/mm (None: too little travel)."""
    if len(pairs) < 3:
        return None
    z = np.array([q[0] for q in pairs])
    f = np.array([q[1] for q in pairs])
    z = z - z.mean()
    denom = float(z @ z)
    if denom < (0.5e-3) ** 2 * len(pairs) / 4:  # under ~0.5 um of travel
        return None
    k = -float(z @ (f - f.mean())) / denom
    return k if k > 0 else None
