"""The DRILLING and REPEAT_DRILLING activity: one cycle around the path (re-planned from the
latest ratings or not), and the rating after it."""

from __future__ import annotations

import numpy as np

from ards.workflow.activity import Activity, ActivityError
from ards.workflow.machine import Event, EventKind
from ards.workflow.moves import SupervisorBase


class DrillingActivity(SupervisorBase):
    def _drill_cycle(self, *, update: bool, rate: bool) -> Activity:
        """One pass around the path; ``update``: lower the points by the damper first."""
        assert self.planner is not None
        d, m = self.cfg.drilling, self.cfg.motion
        cycle = self.state.cycle + 1
        if update:
            self.planner.update(self.levels, rated=rate, contact=self.contact)
            self.replan = False
        if update or self.path is None:
            self.path = self.planner.path()
        self._publish_trajectory(cycle, self.path)
        wps = self.path.waypoints()
        start = tuple(wps[0])
        s0 = float(self.planner.surface[0])
        above = s0 + max(d.lift_for_rating_mm, m.position_tol_mm * 5)
        self.detail = f"cycle {cycle}: to the start of the path"
        if self.arm.distance_to(start) > d.lookahead_mm:
            yield from self._lift_and_travel(
                start[0], start[1], above, s0 + self.cfg.palpation.retract_mm
            )
            self.detail = f"cycle {cycle}: plunge"
            yield from self._move(start, d.plunge_mm_s, spindle=True, what="plunge")
        self.detail = f"cycle {cycle}: drilling"
        k = 1
        last = len(wps) - 1
        feed = d.feed_mm_s
        self.arm.move_to(wps[k], feed, spindle=True)
        deadline = self.now + d.cycle_timeout_s
        n = self.cfg.planner.num_points
        self._pass_sum, self._pass_count = np.zeros(n), np.zeros(n)
        # The feed loop reacts at the step rate (100 Hz); the safety checks still see every
        # sample. Resuming it on every FORCE and ARM_STATE as well tripled its cost.
        self._step_paced = True
        while True:
            moved = False
            while k < last and self.arm.distance_to(wps[k]) < d.lookahead_mm:
                k += 1
                moved = True
            # Bone goes at a rate set by the thrust, so where the burr meets more bone than the
            # step planned for (a bridge), feeding slower lets it cut at a bounded thrust.
            thrust = self.force_n - self._air_zero
            want = d.feed_mm_s * min(
                1.0, max(d.min_feed_fraction, d.thrust_target_n / max(thrust, 1e-6))
            )
            if moved or abs(want - feed) > 0.2 * feed:
                feed = want
                self.arm.move_to(wps[k], feed, spindle=True)
            if k == last and self.arm.arrived(wps[k], m.position_tol_mm):
                break
            if self.now > deadline:
                self._step_paced = False
                raise ActivityError(f"cycle {cycle} not finished after {d.cycle_timeout_s:g} s")
            yield
        self._step_paced = False
        mean = self._pass_sum / np.maximum(self._pass_count, 1)
        self.contact = mean > d.contact_force_n
        self.pass_force = mean
        self._pass_sum = None
        if not rate:
            return Event(EventKind.CYCLE_DONE, average=None)
        yield from self._move(
            (start[0], start[1], above), m.approach_speed_mm_s, spindle=True, what="lift"
        )
        self.detail = f"cycle {cycle}: rating"
        avg = yield from self._rate(cycle)
        self.replan = True
        return Event(EventKind.CYCLE_DONE, average=avg)

    def _rate(self, cycle: int) -> Activity:
        """Bit out of the way, then the injected rater; publishes COMPLETION, returns the mean."""
        assert self.planner is not None and self.surface is not None
        d = self.cfg.drilling
        x, y = d.rate_xy_mm
        top = max(float(self.planner.surface.max()), self.surface.at(x, y))
        z = self.surface.at(x, y) + d.lift_for_rating_mm
        yield from self._lift_and_travel(x, y, z, top + d.lift_for_rating_mm)
        # In the air and still: refresh the force zero (the load cell drifts over a trial), which
        # the cutting-force profile and the guarded moves are measured against.
        yield from self._sleep(self.cfg.motion.settle_s + self.cfg.palpation.zero_window_s)
        self._air_zero = self._still_zero(self.cfg.palpation.zero_window_s, "the air zero")
        self._air_zero_taken = True
        levels = np.asarray(self.rate_fn(), dtype=float)
        n = self.cfg.planner.num_points
        if levels.shape != (n,) or not np.all(np.isfinite(levels)):
            raise ActivityError(f"completion rater gave {levels.shape} levels, need {n} finite")
        self.levels = np.clip(levels, 0.0, 1.0)
        avg = float(self.levels.mean())
        self._publish_completion(cycle, self.levels, avg)
        return avg
