"""The PALPATION activity (Safe Palpation): one round at the strategic points; each press
descends at v_z watching FORCE (the limit) and DEFLECTION (detachable). Every press also fits
the flap's stiffness online (ards.workflow.stiffness); with ``palpation.strategy = "stiffness"``
a confident free / attached decision ends the press earlier, every other check kept."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ards.channels import message_class
from ards.workflow.activity import Activity, ActivityError
from ards.workflow.config import StiffnessConfig
from ards.workflow.gain_check import GainCheckActivity
from ards.workflow.machine import Event, EventKind
from ards.workflow.publishing import WorkflowMsg
from ards.workflow.stiffness import PressEstimator, StiffnessThresholds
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
    # What decided: "stiffness", "deflection" (the paper's rule), "force_limit" or "floor".
    rule: str = ""
    record: PressRecord | None = None


@dataclass
class PressRecord:
    """A press's samples and fits, for the report: the estimator as it was at the decision,
    and the samples until the arm was still (the peak force comes after the stop)."""

    estimator: PressEstimator
    decision_index: int = -1  # the tip sample at which the press was decided (-1: none)
    decision_frame: int = -1  # the frames seen by then
    k_tip_n_mm: float = math.nan
    k_tip_sd_n_mm: float = math.nan
    c_flap_mm_n: float = math.nan
    c_flap_sd_mm_n: float = math.nan
    confidence: float = math.nan
    decided_by: str = ""  # the stiffness decision's source: "tip", "flap" or ""
    state: str = ""  # the stiffness estimate's state at the decision

    def note_decision(self) -> None:
        est = self.estimator
        self.decision_index = len(est.samples) - 1
        self.decision_frame = len(est.frames) - 1
        tip, flap = est.tip.estimate(), est.flap.estimate()
        d = est.decision()
        self.k_tip_n_mm, self.k_tip_sd_n_mm = tip.slope, tip.sd
        self.c_flap_mm_n, self.c_flap_sd_mm_n = flap.slope, flap.sd
        self.confidence, self.decided_by, self.state = d.confidence, d.by, d.state

    @property
    def peak_force_n(self) -> float:
        return max((f for _, _, f in self.estimator.samples), default=0.0)

    def to_dict(self, samples: bool = True) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return round(v, 6) if math.isfinite(v) else None

        est = self.estimator
        d: dict[str, Any] = {
            "peak_force_n": num(self.peak_force_n),
            "k_tip_n_mm": num(self.k_tip_n_mm),
            "k_tip_sd_n_mm": num(self.k_tip_sd_n_mm),
            "c_flap_mm_n": num(self.c_flap_mm_n),
            "c_flap_sd_mm_n": num(self.c_flap_sd_mm_n),
            "confidence": num(self.confidence),
            "stiffness_state": self.state,
            "decided_by": self.decided_by,
        }
        if self.decision_index >= 0:
            _, x, f = est.samples[self.decision_index]
            d["decision"] = {"travel_mm": num(x), "force_n": num(f)}
        if samples:
            d["samples"] = [[round(v, 6) for v in s] for s in est.samples]
            d["frames"] = [[round(v, 6) for v in s] for s in est.frames]
            d["decision_index"] = self.decision_index
            d["decision_frame"] = self.decision_frame
            # The samples the tip fit still weighs (the plot's line): ~3 forgetting lengths.
            lam = est.th.forgetting
            d["fit_memory"] = (
                est.tip.samples if lam >= 1 else min(est.tip.samples, int(3 / (1 - lam)))
            )
        return d


def press_dict(p: PressResult) -> dict[str, Any]:
    """A press as plain data (the report's presses.json and summary): where, what, which rule,
    and the record's fits and samples."""
    d: dict[str, Any] = {
        "round": p.round,
        "point": p.point.sample_index,
        "angle_deg": round(math.degrees(p.point.angle_rad), 2),
        "x_mm": round(p.point.x_mm, 4),
        "y_mm": round(p.point.y_mm, 4),
        "result": "detachable" if p.result == DETACHABLE else "non_detachable",
        "rule": p.rule,
        "reason": p.reason,
        "force_n": round(p.force_n, 5),
    }
    if p.record is not None:
        d.update(p.record.to_dict())
    return d


def thresholds(c: StiffnessConfig) -> StiffnessThresholds:
    return StiffnessThresholds(
        attached_k_n_mm=c.attached_k_n_mm,
        free_k_n_mm=c.free_k_n_mm,
        free_compliance_mm_n=c.free_compliance_mm_n,
        confidence=c.confidence,
        forgetting=c.forgetting,
        flap_forgetting=c.flap_forgetting,
        min_samples=c.min_samples,
        min_frames=c.min_frames,
        min_noise_n=c.min_noise_n,
        min_deflection_noise_mm=c.min_deflection_noise_mm,
        attached_compliance_mm_n=c.attached_compliance_mm_n,
    )


class PalpationActivity(GainCheckActivity):
    presses: list[PressResult]
    _force_count: int  # FORCE samples taken so far (the supervisor counts them)
    _fit_z0 = math.nan  # the tip's z at the press's first fitted sample

    def _palpation_round(self) -> Activity:
        p = self.cfg.palpation
        points = strategic_points(
            self.levels,
            radius_mm=self.cfg.planner.radius_mm,
            num_points=p.num_points,
            strategy=p.points,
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
        rec = PressRecord(
            PressEstimator(thresholds(p.stiffness), self._force_noise(p.zero_window_s))
        )
        try:  # the resistor comes out whatever ends the descent, its own check included
            yield from self._shunt_in(zero, what)
            result, reason, f, rule = yield from self._press_descent(j, sp, s, zero, what, rec)
        finally:
            self._shunt_out()
        z_end = self.arm.tip[2]
        d_end = self.deflection.d_mean_mm if self.deflection is not None else math.nan
        yield from self._record_until_still(rec, zero)
        self._pressing = None
        yield from self._move((sp.x_mm, sp.y_mm, s + p.retract_mm), m.approach_speed_mm_s)
        return PressResult(
            self.state.palpation_round, sp, result, f, d_end, z_end, reason, rule, rec
        )

    def _record_until_still(self, rec: PressRecord, zero: float) -> Activity:
        """``_wait_still``, with the samples until then in the record (the force still rises
        while the arm stops: the press's peak is among them)."""
        est = rec.estimator
        fed = self._force_count
        waiting = self._wait_still("palpation")
        while True:
            if est.samples and self._force_count != fed:  # the press was being fitted
                fed = self._force_count
                est.samples.append((self._force_hist[-1][0], self._travel(), self.force_n - zero))
            try:
                next(waiting)
            except StopIteration:
                return
            yield

    def _travel(self) -> float:
        """The tip's travel since the tip fit's first sample, mm (down = positive)."""
        return self._fit_z0 - self.arm.tip_now()[2]

    def _feed_frame(self, rec: PressRecord, d: Any, zero: float) -> None:
        """A DEFLECTION frame into the flap fit, with the force at its capture time."""
        if d.state == Deflection.STATE_INVALID:
            return
        t = d.utime_frame * 1e-6
        rec.estimator.add_frame(t, self._force_at(t) - zero, float(d.d_mean_mm))

    def _press_descent(
        self, j: int, sp: StrategicPoint, s: float, zero: float, what: str, rec: PressRecord
    ) -> Activity:
        """The press from its start above the surface until a decision; returns (result,
        reason, the force at the decision, the rule that decided)."""
        p, m = self.cfg.palpation, self.cfg.motion
        est = rec.estimator
        by_stiffness = p.strategy == "stiffness"
        fitting = False  # the tip fit starts at the first sample above fit_from_force_n
        bottom_z = max(s - p.max_press_depth_mm, self.arm.floor(sp.x_mm, sp.y_mm))
        bottom = (sp.x_mm, sp.y_mm, bottom_z)
        began = self.now
        seen = self._deflection_count
        fed = self._force_count
        streak = 0
        self.arm.move_to(bottom, p.speed_mm_s)
        deadline = began + (s + p.start_above_mm - bottom_z) / p.speed_mm_s * 1.5 + 5.0
        self._pressing = "palpation press"
        contact: _ContactSpan | None = None  # the force's span since the first contact
        recent: deque[float] = deque(maxlen=4)  # the last forces in contact, for a fall
        while True:
            f = self.force_n - zero
            if not fitting and abs(f) >= p.stiffness.fit_from_force_n:
                fitting = True
                self._fit_z0 = self.arm.tip_now()[2]
            if fitting and self._force_count != fed:
                fed = self._force_count
                est.add_force(self._force_hist[-1][0], self._travel(), f)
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
                    est.restart_tip()  # the points before the fall lie on another line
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
                rule = "force_limit"
                break
            d = self.deflection
            new_frame = self._deflection_count != seen and d is not None
            if new_frame:
                seen = self._deflection_count
                if d.utime_frame >= int(began * 1e6):
                    self._feed_frame(rec, d, zero)
            if by_stiffness and contact is not None:
                dec = est.decision()
                if dec.state != "undecided":
                    self.arm.stop()
                    free = dec.state == "free"
                    result = DETACHABLE if free else NON_DETACHABLE
                    reason = f"{dec.state} ({dec.by}, p {dec.confidence:.3f}) at {f:+.3f} N"
                    rule = "stiffness"
                    break
            if new_frame and d.utime_frame >= int(began * 1e6):
                streak = streak + 1 if self.is_detachable(d) else 0
                if streak >= p.detachable_frames:
                    self.arm.stop()
                    result, reason = DETACHABLE, f"dD {d.d_mean_mm:+.3f} mm at {f:+.3f} N"
                    rule = "deflection"
                    break
            if self.arm.arrived(bottom, m.position_tol_mm):
                result, reason = NON_DETACHABLE, "press floor reached without deflection"
                rule = "floor"
                break
            if self.now > deadline:
                raise ActivityError(f"palpation point {j + 1}: press did not end in time")
            yield
        rec.note_decision()
        return result, reason, f, rule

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
