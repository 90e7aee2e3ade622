"""The one workflow config: every parameter of a trial, with the paper's values as defaults.

``default.toml`` next to this file spells out the same defaults with their reasons; a lab copies
it and edits. ``load_config(None)`` is the defaults; ``load_config(path)`` reads a TOML file over
them (unknown keys, wrong types and out-of-range values are refused naming the field).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from ards.config import ConfigError, load_toml
from ards.planner import PlannerConfig

POSITIVE = {"min": 1e-9}


@dataclass
class TouchOffConfig:
    """Surface estimate: touch the shell with the still drill at a few points and fit a surface."""

    ring_points: int = field(default=6, metadata={"min": 3})  # per ring, evenly spaced
    # Ring radii beyond the drilling circle's radius: on the outer shell, clear of the groove.
    ring_offsets_mm: list[float] = field(default_factory=lambda: [0.8, 1.6])
    centre: bool = False  # also touch the circle's centre (the flap: only on an undrilled egg)
    speed_mm_s: float = field(default=0.25, metadata=POSITIVE)  # down to the surface's bound
    # Below the upper bound of the surface the touch slows down. Past the contact threshold the
    # force keeps rising by the contact's stiffness (shell and clamp in series: up to ~65 N/mm)
    # times the travel until the arm has stopped: up to a sample (7.8 ms) to see it, 10-14 ms of
    # latency and the braking, ~26 ms. At 0.25 mm/s a touch ended at 0.2-0.4 N; at 0.08 mm/s and
    # 0.05 N it still reached 0.16 N on a stiff egg; at 0.06 mm/s from 0.02 N the worst case is
    # 0.02 + 65 x 0.06 x 0.026 = 0.12 N, under the 0.15 N bound.
    contact_speed_mm_s: float = field(default=0.06, metadata=POSITIVE)
    # |Fz| that means contact: 10 x the load cell's noise (~2 mN rms), far above its drift over a
    # touch (the zero is taken at each touch's start).
    contact_force_n: float = field(default=0.02, metadata=POSITIVE)
    # The touch stops when |Fz| plus its rise over this lead (the arm's latency and a sample)
    # reaches contact_force_n, as the palpation press does.
    stop_lead_s: float = field(default=0.02, metadata={"min": 0.0})
    # Each touch starts this far above an upper bound of the surface there, and slows down to
    # contact_speed_mm_s below it (ards.workflow.surface.touch_upper_bound): the origin's height
    # (the rings lie lower on a convex specimen; a 3 deg tilt lifts them at most 0.25 mm, less
    # than the curvature drops them), or the plane through the first ring's touches so far plus
    # prediction_margin_mm (three points of a ring miss the far side of the population's most
    # elliptic shells, radii 19 and 34 mm, by up to 0.56 mm), or, for the outer rings, the first
    # ring's plane plus outer_margin_mm (they lie at most 0.01 mm above it, along the flatter
    # axis; with three points a ring, the first ring's margin).
    start_above_mm: float = field(default=0.45, metadata=POSITIVE)
    prediction_margin_mm: float = field(default=0.6, metadata={"min": 0.0})
    outer_margin_mm: float = field(default=0.05, metadata={"min": 0.0})
    clearance_mm: float = field(default=1.0, metadata=POSITIVE)  # travel height between points
    max_travel_mm: float = field(default=2.5, metadata=POSITIVE)  # give up below start - this
    z_min_mm: float = -2.5  # nothing below this is commanded before the surface is known
    max_residual_mm: float = field(default=0.05, metadata=POSITIVE)  # worse fit: abort

    def validate(self) -> None:
        if len(self.ring_offsets_mm) + int(self.centre) < 2 or any(
            o <= 0 for o in self.ring_offsets_mm
        ):
            raise ConfigError(
                f"touch_off.ring_offsets_mm = {self.ring_offsets_mm!r}: need two rings outside "
                "the circle (positive offsets), or one and the centre, to fit the curvature"
            )


@dataclass
class MotionConfig:
    safe_z_mm: float = 3.0  # travel height above the task origin
    # Where the tip waits while the vision baseline is taken: out of the stereo crop, so the bit
    # is not part of the initial depth.
    park_xy_mm: list[float] = field(default_factory=lambda: [0.0, -10.0])
    travel_speed_mm_s: float = field(default=5.0, metadata=POSITIVE)
    approach_speed_mm_s: float = field(default=2.0, metadata=POSITIVE)  # near the surface
    position_tol_mm: float = field(default=0.01, metadata=POSITIVE)
    settle_s: float = field(default=0.2, metadata={"min": 0.0})
    move_timeout_s: float = field(default=5.0, metadata=POSITIVE)  # beyond distance / speed
    guard_force_n: float = field(default=0.30, metadata=POSITIVE)  # unexpected contact on moves
    keepalive_s: float = field(default=0.2, metadata=POSITIVE)  # re-send the last arm command

    def validate(self) -> None:
        if len(self.park_xy_mm) != 2:
            raise ConfigError(f"motion.park_xy_mm = {self.park_xy_mm!r}: expected [x, y]")


@dataclass
class DrillingConfig:
    # Along the path, spindle on. Bone goes at a rate set by the thrust (Preston), so the thrust
    # of a pass grows with feed x the damper's step: 1 mm/s with 0.015 mm keeps it near 0.5 N.
    feed_mm_s: float = field(default=1.0, metadata=POSITIVE)
    plunge_mm_s: float = field(default=0.1, metadata=POSITIVE)  # down into the groove
    lookahead_mm: float = field(default=0.3, metadata=POSITIVE)  # path follower carrot distance
    # Above this thrust the feed drops in proportion (thrust_target / thrust), down to
    # min_feed_fraction of feed_mm_s: a burr meeting a bridge slows instead of pushing harder.
    thrust_target_n: float = field(default=0.8, metadata=POSITIVE)
    min_feed_fraction: float = field(default=0.2, metadata={"min": 0.01, "max": 1.0})
    # The CNN rates with the bit out of the way: lifted, over rate_xy_mm (the flap's centre is
    # clear of all 32 points), lift_for_rating_mm above the surface there.
    lift_for_rating_mm: float = field(default=0.5, metadata={"min": 0.0})
    rate_xy_mm: list[float] = field(default_factory=lambda: [0.0, 0.0])
    # Rate the specimen once before the first cycle: a partly drilled one starts at its groove
    # (planner.seed_quantile) and goes straight to palpation if already past the gate.
    rate_before_drilling: bool = True
    completion_gate: float = field(default=0.80, metadata={"min": 0.0, "max": 1.0})
    repeat_cycles: int = field(default=10, metadata={"min": 1})
    # The paper repeats the latest path unchanged, relying on bone the elastic shell left behind.
    # When the groove follows the path closely (a light thrust leaves little behind), the path
    # at the 80 % gate is about as deep as the groove and repeating it removes nothing; so by
    # default each repeat cycle still lowers the points by the damper (on the last ratings,
    # recognition suspended) toward the floor set from the estimated thickness. False: the
    # paper's unchanged path.
    repeat_descends: bool = True
    cycle_timeout_s: float = field(default=120.0, metadata=POSITIVE)
    # Mean force at a point during a pass above which the drill was cutting bone there (the
    # planner lets such a point below its safe floor; planner.thickness_min_mm).
    contact_force_n: float = field(default=0.02, metadata=POSITIVE)

    def validate(self) -> None:
        if len(self.rate_xy_mm) != 2:
            raise ConfigError(f"drilling.rate_xy_mm = {self.rate_xy_mm!r}: expected [x, y]")


@dataclass
class StiffnessConfig:
    """The stiffness rule (``palpation.strategy = "stiffness"``, ards.workflow.stiffness): the
    press stops once the flap is judged free or attached from its online stiffness with at least
    ``confidence``. The defaults are the egg's; a specimen's workflow profile sets its own."""

    # The tip's stiffness (force against the tip's travel) is the flap's in series with the
    # egg's support (clamp, load cell, shell: 30-80 N/mm, sim_devices/params.py). An attached
    # flap reads 30-33 N/mm in the lockstep runtime (near-complete-attached, seed 1), one held by
    # a few bridges down to 6.3 N/mm (which at 8 N/mm went on to the force limit): attached
    # above 5 N/mm, twice the stiffest flap that thin ligaments hold. A flap on its membrane
    # alone (heave K_h 1.2-2.4 N/mm, tilt 1.0-1.5 x a Winkler foundation) gives
    # 1 / (1/K_h + x^2 / k_tilt) = 0.45-1.15 N/mm at the press point (x = 2.4 mm from the
    # centre): free below 1.5 N/mm. Between the two (thin ligaments still
    # hold it: 1.3-2.6 N/mm measured) nothing is decided, and the press goes on to the paper's
    # rule or the force limit (which often snap those ligaments: the flap then comes free).
    attached_k_n_mm: float = field(default=5.0, metadata=POSITIVE)
    free_k_n_mm: float = field(default=1.5, metadata=POSITIVE)
    # The flap's own compliance, |dD| against the force at the frame's time: a free egg flap
    # heaves 1 / K_h = 0.42-0.83 mm/N; an attached one does not move (< 0.02 mm/N measured).
    free_compliance_mm_n: float = field(default=0.35, metadata=POSITIVE)
    # Where the bone around the window bends (a skull), the flap's compliance against its rim
    # below this says attached, and a soft tip alone never says free (stiffness.classify);
    # 0: off (the egg's rigid shell: the tip's stiffness is the flap's).
    attached_compliance_mm_n: float = field(default=0.0, metadata={"min": 0.0})
    # P(k beyond its threshold) under the estimate's Gaussian that decides.
    confidence: float = field(default=0.99, metadata={"min": 0.5, "max": 0.999999})
    # Per FORCE sample (128 /s): older samples weigh forgetting^age, a memory of ~1 / (1 - f)
    # = 20 samples (0.16 s, 8 um of travel at 0.05 mm/s); per DEFLECTION frame (20 /s): 10.
    # A bridge that cracks without a fall of the force (a fall restarts the fit), 30 -> 1 N/mm:
    # the estimate is half-way after ~33 samples, confidently free after ~96 (tests).
    forgetting: float = field(default=0.95, metadata={"min": 0.5, "max": 1.0})
    flap_forgetting: float = field(default=0.9, metadata={"min": 0.5, "max": 1.0})
    # Fewest samples (frames) before a fit's slope counts: a line through 3 noisy points says
    # little about its own noise.
    min_samples: int = field(default=5, metadata={"min": 3})
    min_frames: int = field(default=4, metadata={"min": 3})
    # The tip fit starts at the first sample above this (7 x the 2 mN noise), before the
    # contact threshold: an attached flap gains 0.05 N in ~2 samples, and every sample counts.
    fit_from_force_n: float = field(default=0.015, metadata=POSITIVE)
    # Least noise the fits assume: the force's (the press's own air noise when larger) and
    # dD's (the detector's noise over a flap at rest is ~1-3 um).
    min_noise_n: float = field(default=0.001, metadata=POSITIVE)
    min_deflection_noise_mm: float = field(default=0.003, metadata=POSITIVE)

    def validate(self) -> None:
        if self.attached_compliance_mm_n >= self.free_compliance_mm_n:
            raise ConfigError(
                f"palpation.stiffness.attached_compliance_mm_n = "
                f"{self.attached_compliance_mm_n!r}: must be below free_compliance_mm_n "
                f"({self.free_compliance_mm_n!r})"
            )
        if self.free_k_n_mm > self.attached_k_n_mm:
            raise ConfigError(
                f"palpation.stiffness.free_k_n_mm = {self.free_k_n_mm!r}: above "
                f"attached_k_n_mm ({self.attached_k_n_mm!r})"
            )


POINT_CHOICES = ("lowest_completion", "fixed")
STRATEGY_CHOICES = ("deflection", "stiffness")


@dataclass
class PalpationConfig:
    speed_mm_s: float = field(default=0.05, metadata=POSITIVE)  # |v_z| of the press
    force_limit_n: float = field(default=0.40, metadata=POSITIVE)  # |Fz|_max
    # The press is stopped on the sample at which |Fz| plus its rise over this lead reaches the
    # limit: the arm stops 10-14 ms after a command and the force keeps rising until then (by
    # ~0.1 N at an attached flap's ~70 N/mm). 0 = stop only once the sample itself is at 0.40 N.
    stop_lead_s: float = field(default=0.03, metadata={"min": 0.0})
    depth_threshold_mm: float = field(default=0.12, metadata=POSITIVE)  # |dD|_max
    # dD is the flap against the bone outside the path. Where that bone bends under a press
    # (a skull), the detector measures against a rim this wide just outside the groove
    # (detector segmentation.outer_width_mm); 0: the detector's whole outer area (the egg's).
    rim_width_mm: float = field(default=0.0, metadata={"min": 0.0})
    num_points: int = field(default=4, metadata={"min": 1})
    min_detachable: int = field(default=3, metadata={"min": 1})  # 3 of 4: the flap is free
    # The decision rule: "deflection", the paper's (|dD| > depth_threshold_mm over
    # detachable_frames: detachable; the force limit: not); "stiffness" adds the earlier
    # decision of the online stiffness ([palpation.stiffness]), every check of the press kept.
    strategy: str = "deflection"
    # Where to press: lowest_completion: the circle is cut into num_points equal sectors
    # (starting at sector_offset_deg); in each, the press goes to the sample point rated least
    # complete, inset_mm inside the path, on the flap. fixed: the angles in fixed_angles_deg.
    points: str = field(default="lowest_completion", metadata={"choices": POINT_CHOICES})
    fixed_angles_deg: list[float] = field(default_factory=lambda: [45.0, 135.0, 225.0, 315.0])
    sector_offset_deg: float = 0.0
    # The detector measures the flap's mean deflection; a free flap pressed near its edge mostly
    # tilts (the mean moves ~1/3 of the press point at 0.8 mm inside the path), nearer the
    # centre it heaves (~1/2 at 1.6 mm inside), so the press goes 1.6 mm inside the path.
    inset_mm: float = field(default=1.6, metadata={"min": 0.0})
    # The press starts this high above the touched-off surface (known to ~0.01 mm).
    start_above_mm: float = field(default=0.1, metadata=POSITIVE)
    retract_mm: float = field(default=1.0, metadata=POSITIVE)  # lift between points
    max_press_depth_mm: float = field(default=0.45, metadata=POSITIVE)  # below the surface
    detachable_frames: int = field(default=2, metadata={"min": 1})  # consecutive, to decide
    zero_window_s: float = field(default=0.25, metadata=POSITIVE)  # force zero before a press
    # A held reading that still has noise (the stuck-code check cannot see it): once the tip has
    # advanced held_min_advance_mm past the first contact, the force must have risen by at least
    # held_stiffness_ratio x the shell stiffness measured at touch-off x the advance (a free
    # flap on its membrane rises at ~2 % of the shell's stiffness, so 0.3 % never misfires).
    held_min_advance_mm: float = field(default=0.03, metadata=POSITIVE)
    held_stiffness_ratio: float = field(default=0.003, metadata={"min": 0.0})  # 0 = off
    stiffness: StiffnessConfig = field(default_factory=StiffnessConfig)

    def validate(self) -> None:
        if self.strategy in POINT_CHOICES:
            raise ConfigError(
                f"palpation.strategy = {self.strategy!r}: the press points are "
                f"palpation.points now (points = {self.strategy!r}); strategy is the decision "
                f"rule: one of {', '.join(STRATEGY_CHOICES)}"
            )
        if self.strategy not in STRATEGY_CHOICES:
            raise ConfigError(
                f"palpation.strategy = {self.strategy!r}: must be one of "
                f"{', '.join(STRATEGY_CHOICES)}"
            )
        if self.min_detachable > self.num_points:
            raise ConfigError(
                f"palpation.min_detachable = {self.min_detachable}: "
                f"more than num_points ({self.num_points})"
            )
        if self.points == "fixed" and len(self.fixed_angles_deg) != self.num_points:
            raise ConfigError(
                f"palpation.fixed_angles_deg = {self.fixed_angles_deg!r}: "
                f"need num_points ({self.num_points}) angles"
            )


@dataclass
class ExceptionConfig:
    """Significant deflection while drilling (a crack or a flap that moved): stop for a check."""

    enabled: bool = True
    threshold_mm: float = field(default=0.12, metadata=POSITIVE)
    consecutive_frames: int = field(default=3, metadata={"min": 1})


@dataclass
class SafetyConfig:
    force_rate_hz: float = field(default=128.0, metadata=POSITIVE)
    # The watchdog is checked at every step (100 Hz), so a stop comes up to a step after the
    # timeout: 2.5 periods (19.5 ms) keep the stop within 3 periods of the first sample that
    # does not come (19.5 + 10 - 7.8 = 21.7 ms <= 23.4 ms; with 3 periods a dropout's stop came
    # 25.4 ms after it), and still let a sample be 11.7 ms late. A host that wakes processes
    # later widens it (deploy/rig/workflow-slow-host.toml).
    force_timeout_periods: float = field(default=2.5, metadata=POSITIVE)
    hard_force_limit_n: float = field(default=2.0, metadata=POSITIVE)  # any phase
    palpation_deflection_timeout_s: float = field(default=0.5, metadata=POSITIVE)
    drilling_deflection_timeout_s: float = field(default=5.0, metadata={"min": 0.0})  # 0 = off
    arm_state_timeout_s: float = field(default=0.25, metadata=POSITIVE)
    startup_timeout_s: float = field(default=5.0, metadata=POSITIVE)  # devices to appear
    # A new ARM_COMMAND not acknowledged (ARM_STATE.seq_ack) within this: the arm, or its
    # reports, are not following (a frozen state, a dead bridge that still publishes).
    arm_ack_timeout_s: float = field(default=0.15, metadata=POSITIVE)
    # ARM_STATE that repeats its tip to the bit this many times while it reports a velocity.
    arm_frozen_states: int = field(default=2, metadata={"min": 1})
    # A still tip in the air (the zero window before a touch or a press, the descent before
    # contact): the reading's slope must stay within this (a drifting zero), N/s.
    max_air_drift_n_s: float = field(default=0.025, metadata=POSITIVE)
    # A load cell under a specimen is only ever pressed: a reading this far below the last air
    # zero is a drifting or miscalibrated sensor, N (readings go down to -0.008 N in trials).
    max_below_zero_n: float = field(default=0.10, metadata=POSITIVE)
    # A FORCE source not heard for this long has gone; another identity after that is a
    # restarted sampler (picked up while idle), before it a second source on the channel.
    source_quiet_s: float = field(default=0.5, metadata=POSITIVE)
    # The gain check with the load cell's shunt-calibration resistor (ards.sampler.shunt):
    # "auto" where the sampler has a shunt line, "required" (no touch or press without one),
    # "off". The resistor's step must read as its certificate says within gain_tolerance.
    gain_check: str = field(default="auto", metadata={"choices": ("auto", "required", "off")})
    gain_tolerance: float = field(default=0.05, metadata={"min": 0.001, "max": 0.5})
    # With the resistor in and the tip in contact, a fall of the reading this large makes the
    # press stop and switch the resistor out and in again: a crack, or a gain that changed, N.
    gain_drop_n: float = field(default=0.02, metadata=POSITIVE)

    @property
    def force_timeout_s(self) -> float:
        return self.force_timeout_periods / self.force_rate_hz


@dataclass
class LimitsConfig:
    max_drilling_cycles: int = field(default=200, metadata={"min": 1})  # repeat cycles included
    max_palpation_rounds: int = field(default=8, metadata={"min": 1})
    max_trial_time_s: float = field(default=6000.0, metadata=POSITIVE)


@dataclass
class WorkflowConfig:
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    touch_off: TouchOffConfig = field(default_factory=TouchOffConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    drilling: DrillingConfig = field(default_factory=DrillingConfig)
    palpation: PalpationConfig = field(default_factory=PalpationConfig)
    exception: ExceptionConfig = field(default_factory=ExceptionConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    workflow_rate_hz: float = field(default=10.0, metadata=POSITIVE)


def default_config_path() -> Path:
    return Path(str(resources.files("ards.workflow").joinpath("default.toml")))


def load_config(path: str | Path | None = None) -> WorkflowConfig:
    return load_toml(WorkflowConfig, path)


def profile_names() -> list[str]:
    """The workflow's specimen profiles (``profiles/<name>.toml``)."""
    root = resources.files("ards.workflow").joinpath("profiles")
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def profile_path(name: str) -> Path:
    if name not in profile_names():
        raise ConfigError(
            f"specimen = {name!r}: unknown workflow profile (known: {', '.join(profile_names())})"
        )
    return Path(str(resources.files("ards.workflow").joinpath("profiles", f"{name}.toml")))


def load_profile(name: str) -> WorkflowConfig:
    """The workflow for specimen ``name``: its profile's priors and geometry over the defaults
    (``egg`` gives exactly the defaults)."""
    return load_config(profile_path(name))
