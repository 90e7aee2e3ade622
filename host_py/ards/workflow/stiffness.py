"""Online stiffness of a pressed flap: recursive least squares with forgetting, and the
free / attached decision with its confidence.

The seed paper judges a press by the flap's deflection alone (|dD| > 0.12 mm: detachable) and
names the next step (section 5): for a flexible specimen, estimate the stiffness from the force.
During a press two lines are fitted online, each with an intercept (the contact point and the
vision's zero are not known exactly):

* force against the tip's travel, ``F = a + k * travel`` (every FORCE sample, the tip from
  ARM_STATE): k is the stiffness at the tip, the flap in series with the specimen's support
  (clamp, load cell, shell). The tip's position is the well-known regressor, the force the
  noisy measurement.
* the flap's deflection against the force, ``dD = b + c * F`` (every DEFLECTION frame, paired
  with the force at the frame's capture time, not the force now: the vision runs at 20 Hz with
  ~50 ms latency). c is the flap's compliance (mm/N), 1/c its own stiffness; fitted this way
  round because the force is well known and dD is the noisy one, and because an attached flap
  has c ~ 0 (a stiffness would go to infinity through noise of either sign).

``LineFit`` is the estimator: weighted least squares whose weights decay by ``forgetting`` per
sample (exactly what RLS with a forgetting factor computes, kept as the 2x2 normal equations
rather than the RLS gain recursion: no initial covariance to choose, and the residual noise
comes out of the same sums). The slope's variance is the residual noise variance (never below
a stated floor: the sensor's noise measured in the air) times the slope's element of the
inverse normal matrix. With forgetting, data older than ~1 / (1 - forgetting) samples fade: when
a bridge cracks and the stiffness drops, the estimate follows within a few such lengths.

``classify`` turns the two estimates into a decision: attached when the tip stiffness is above
``attached_k_n_mm`` with probability >= ``confidence`` under its Gaussian (and the flap's
compliance does not say free); free when the tip stiffness is between 0 and ``free_k_n_mm``, or
the flap's compliance above ``free_compliance_mm_n``, with that probability. Between the two
thresholds nothing is decided and the press goes on (the deflection rule and the force limit
still end it). The thresholds are the workflow config's ([palpation.stiffness]), set per
specimen by its workflow profile.

Hand-written (some 60 lines of numpy) rather than a Kalman filter library: the fit is two
parameters in closed form, and the libraries' RLS filters give weights but not the parameters'
variance from the residuals, which the decision needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def normal_cdf(x: float) -> float:
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


@dataclass(frozen=True)
class Estimate:
    slope: float  # the fitted slope (N/mm for the tip, mm/N for the flap)
    sd: float  # its standard deviation (inf until it is determined)
    intercept: float
    noise_sd: float  # the residual noise used (the fit's, or the floor)
    samples: int  # samples fed so far
    effective: float  # the sum of the weights: the samples the fit still remembers

    def p_above(self, threshold: float) -> float:
        """P(slope > threshold) under the estimate's Gaussian (0.5 when undetermined)."""
        if not math.isfinite(self.sd) or not math.isfinite(self.slope):
            return 0.5
        if self.sd <= 0:
            return 1.0 if self.slope > threshold else 0.0
        return normal_cdf((self.slope - threshold) / self.sd)

    def p_within(self, threshold: float) -> float:
        """P(|slope| < threshold); 0.5 when undetermined."""
        if not math.isfinite(self.sd) or not math.isfinite(self.slope):
            return 0.5
        return 1.0 - self.p_beyond(threshold)

    def p_beyond(self, threshold: float) -> float:
        """P(|slope| > threshold): a slope of either sign (dD's sign is the camera's); 0.5
        when undetermined."""
        if not math.isfinite(self.sd) or not math.isfinite(self.slope):
            return 0.5
        return self.p_above(threshold) + 1.0 - self.p_above(-threshold)


UNDETERMINED = Estimate(math.nan, math.inf, math.nan, math.nan, 0, 0.0)


class LineFit:
    """``y = intercept + slope * x`` by recursive least squares with exponential forgetting.

    ``forgetting`` (0 < f <= 1) multiplies the weight of every earlier sample at each new one
    (1: ordinary least squares); ``noise_floor`` is the least residual standard deviation the
    slope's variance assumes (the fit's own residuals say less than the truth over a few
    samples); ``min_samples`` (>= 3) before the slope has a finite variance.
    """

    def __init__(self, forgetting: float = 1.0, noise_floor: float = 0.0, min_samples: int = 3):
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting = {forgetting!r}: must be in (0, 1]")
        if noise_floor < 0:
            raise ValueError(f"noise_floor = {noise_floor!r}: must be >= 0")
        self.forgetting = forgetting
        self.noise_floor = noise_floor
        self.min_samples = max(int(min_samples), 3)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new press)."""
        self._ref: tuple[float, float] | None = None  # the first sample: conditioning
        self._s = np.zeros((2, 2))  # sum w [1, x] [1, x]^T
        self._r = np.zeros(2)  # sum w [1, x] y
        self._yy = 0.0  # sum w y^2
        self._w = 0.0  # sum w
        self.samples = 0

    def update(self, x: float, y: float) -> None:
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        if self._ref is None:
            self._ref = (x, y)
        dx, dy = x - self._ref[0], y - self._ref[1]
        lam = self.forgetting
        phi = np.array([1.0, dx])
        self._s = lam * self._s + np.outer(phi, phi)
        self._r = lam * self._r + phi * dy
        self._yy = lam * self._yy + dy * dy
        self._w = lam * self._w + 1.0
        self.samples += 1

    def estimate(self) -> Estimate:
        if self._ref is None or self.samples < 2:
            return UNDETERMINED
        det = float(np.linalg.det(self._s))
        # No spread in x (the tip stood still): the slope is not determined.
        if det <= 1e-12 * max(self._s[0, 0] * self._s[1, 1], 1e-300):
            return UNDETERMINED
        inv = np.linalg.inv(self._s)
        theta = inv @ self._r
        sse = max(self._yy - float(theta @ self._r), 0.0)
        dof = self._w - 2.0
        resid_sd = math.sqrt(sse / dof) if dof > 0 else math.inf
        noise = max(resid_sd, self.noise_floor) if math.isfinite(resid_sd) else self.noise_floor
        intercept = float(theta[0] + self._ref[1] - theta[1] * self._ref[0])
        if self.samples < self.min_samples or not math.isfinite(noise):
            sd = math.inf
        else:
            sd = noise * math.sqrt(max(float(inv[1, 1]), 0.0))
        return Estimate(float(theta[1]), sd, intercept, noise, self.samples, self._w)


@dataclass(frozen=True)
class Decision:
    state: str  # "attached", "free" or "undecided"
    confidence: float  # the probability of the state decided (of the likelier one if undecided)
    by: str  # what decided: "tip" (tip-travel stiffness), "flap" (dD compliance) or ""


def classify(
    tip: Estimate,
    flap: Estimate,
    *,
    attached_k_n_mm: float,
    free_k_n_mm: float,
    free_compliance_mm_n: float,
    confidence: float,
    attached_compliance_mm_n: float = 0.0,
) -> Decision:
    """Free or attached from the two estimates, when either is confident enough.

    Free wins over attached: a flap whose deflection clearly follows the force is free
    whatever the tip feels (the support's own compliance is in series with the tip), and the
    deflection rule would call it detachable too.

    ``attached_compliance_mm_n`` > 0 is for a specimen whose bone around the window bends (a
    skull): there a soft tip is no sign of a free flap (an attached flap in soft bone feels as
    soft), and the flap against its rim decides. Attached when its compliance is below that
    with the confidence; a soft tip says free only once the flap's compliance is confidently
    above it as well."""
    p_free_flap = flap.p_beyond(free_compliance_mm_n)
    # A free flap is soft, not negative: a force that falls as the tip advances is a bridge
    # giving way, and the fit is no stiffness until it has followed the drop.
    p_free_tip = tip.p_above(0.0) - tip.p_above(free_k_n_mm)
    if p_free_flap >= confidence:
        return Decision("free", p_free_flap, "flap")
    bending = attached_compliance_mm_n > 0
    if bending:
        p_moves = flap.p_beyond(attached_compliance_mm_n)
        p_free_tip = min(p_free_tip, p_moves)
        p_att_flap = flap.p_within(attached_compliance_mm_n)
        if p_att_flap >= confidence:
            return Decision("attached", p_att_flap, "flap")
    if p_free_tip >= confidence:
        return Decision("free", p_free_tip, "tip")
    p_att = tip.p_above(attached_k_n_mm)
    # An attached decision also needs the flap's compliance not to say free. Only an estimate
    # that can tell the two apart objects (sd below the threshold): over the first frames the
    # force has hardly moved, the compliance is all uncertainty, and |c| > threshold is likely
    # under so wide a Gaussian whatever the flap does.
    informative = flap.sd < free_compliance_mm_n
    if p_att >= confidence and not (informative and p_free_flap > 0.5):
        return Decision("attached", p_att, "tip")
    p = max(p_att, p_free_tip, p_free_flap)
    return Decision("undecided", p, "")


@dataclass(frozen=True)
class StiffnessThresholds:
    """What ``PressEstimator`` needs of the workflow config (``[palpation.stiffness]``)."""

    attached_k_n_mm: float
    free_k_n_mm: float
    free_compliance_mm_n: float
    confidence: float
    forgetting: float
    flap_forgetting: float
    min_samples: int
    min_frames: int
    min_noise_n: float
    min_deflection_noise_mm: float
    attached_compliance_mm_n: float = 0.0


class PressEstimator:
    """One press's two fits, the samples they were fed (for the report) and the decision.

    ``add_force(t, travel_mm, force_n)`` on every FORCE sample in contact; ``add_frame(t,
    force_n, d_mm)`` on every DEFLECTION frame, with the force at the frame's capture time;
    ``decision()`` at any moment; ``restart_tip()`` after a crack (the force fell: the points
    before it lie on another line)."""

    def __init__(self, th: StiffnessThresholds, noise_n: float) -> None:
        self.th = th
        self.tip = LineFit(th.forgetting, max(noise_n, th.min_noise_n), th.min_samples)
        self.flap = LineFit(th.flap_forgetting, th.min_deflection_noise_mm, th.min_frames)
        self.samples: list[tuple[float, float, float]] = []  # (t, tip travel, force)
        self.frames: list[tuple[float, float, float]] = []  # (t frame, force then, dD)

    def add_force(self, t: float, travel_mm: float, force_n: float) -> None:
        self.samples.append((t, travel_mm, force_n))
        self.tip.update(travel_mm, force_n)

    def add_frame(self, t: float, force_n: float, d_mm: float) -> None:
        if not (math.isfinite(force_n) and math.isfinite(d_mm)):
            return
        self.frames.append((t, force_n, d_mm))
        self.flap.update(force_n, d_mm)

    def restart_tip(self) -> None:
        self.tip.reset()

    def decision(self) -> Decision:
        th = self.th
        return classify(
            self.tip.estimate(),
            self.flap.estimate(),
            attached_k_n_mm=th.attached_k_n_mm,
            free_k_n_mm=th.free_k_n_mm,
            free_compliance_mm_n=th.free_compliance_mm_n,
            confidence=th.confidence,
            attached_compliance_mm_n=th.attached_compliance_mm_n,
        )
