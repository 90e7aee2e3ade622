"""The bridge's controller: ARM_COMMAND in, joint targets out, ARM_STATE from measured joints.

Two layers, each with one job:

* the task-space reference: the contract's motion law for every mode (HOLD, MOVE_TO on a
  straight line with bounded speed and acceleration, VELOCITY with its 0.5 s watchdog, STOP,
  RETRACT, the spindle, the workspace box) is the one the simulated task-space arm executes, so
  the bridge runs that same object (``ards.arm_motion.TaskSpaceArm``, without latency) as its
  reference generator instead of a second copy of the law;
* the joint-space tracker: each driver period one step of weighted damped least squares on the
  tip position and the tool axis (kept vertical, burr down), from the last joint *target* (open
  loop on the commanded joints, as position-controlled robots are driven), the redundancy pulled
  toward the home posture in the null space. Damping grows and the reference slows as the
  manipulability drops; joint velocity limits scale the whole step (the path stays straight).

Refused, never clipped: a MOVE_TO target whose inverse kinematics leaves the joint limits (or
does not converge), a step that would take a joint past its limit (less a margin) or deeper
into a singular configuration. The arm holds, and ARM_STATE carries the fault. Fault codes are
the contract's: joint limits, workspace and singularity are FAULT_WORKSPACE; a silent driver
and a tracking error are FAULT_DRIVE; the arm-side guard's command watchdog is
FAULT_COMMAND_TIMEOUT and its FORCE checks FAULT_DRIVE; each with its message.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from ards_msgs.enums import ArmCommandMode as Mode
from ards_msgs.enums import ArmStateFault as Fault

from ards.arm_motion import ArmConfig, TaskSpaceArm
from ards.bridge.guard import ArmGuard, ArmGuardConfig
from ards.bridge.kinematics import Kinematics
from ards.bridge.model import ControlConfig

DOWN = np.array([0.0, 0.0, -1.0])  # the tool axis the controller keeps: burr pointing down
MOTION_MODES = (Mode.MOVE_TO, Mode.VELOCITY)


def make_reference(
    cfg: ControlConfig, clock: Callable[[], float], start_mm: np.ndarray
) -> TaskSpaceArm:
    """The contract's task-space motion law, without latency (see the module docstring)."""
    arm_cfg = ArmConfig(
        max_speed_mm_s=cfg.max_speed_mm_s,
        default_speed_mm_s=cfg.default_speed_mm_s,
        max_accel_mm_s2=cfg.max_accel_mm_s2,
        latency_s=0.0,
        latency_jitter_s=0.0,
        velocity_timeout_s=cfg.velocity_timeout_s,
        workspace_min_mm=cfg.workspace_min_mm,
        workspace_max_mm=cfg.workspace_max_mm,
        safe_height_mm=cfg.safe_height_mm,
        start_mm=(float(start_mm[0]), float(start_mm[1]), float(start_mm[2])),
    )
    return TaskSpaceArm(arm_cfg, clock=clock)


class TaskController:
    def __init__(
        self,
        kin: Kinematics,
        clock: Callable[[], float],
        q_start: np.ndarray,
        guard: ArmGuardConfig | None = None,
    ) -> None:
        self.kin = kin
        self.cfg = kin.model.control
        self.clock = clock
        self.q_cmd = np.asarray(q_start, dtype=float).copy()
        self.q_meas = self.q_cmd.copy()
        self.home = np.asarray(kin.model.home_q or q_start, dtype=float)
        _, _, jt, _ = kin.jacobians(self.home)
        self.w_home = kin.manipulability(jt)
        self.ref = make_reference(self.cfg, clock, kin.tip_mm(self.q_cmd))
        self.guard = ArmGuard(guard or ArmGuardConfig())
        self.guard_latched = False
        self._cmd_after_trip = False
        self._refusal: tuple[int, str] | None = None
        self._ik_cache: dict[tuple[float, float, float], str | None] = {}
        self._w_prev = math.inf
        self.w_rel = 1.0  # manipulability now, relative to the home posture's
        self.speed_scale = 1.0  # how much the last step slowed the reference (1 = not at all)
        self.tracking_error_mm = 0.0

    # --- inputs ---------------------------------------------------------------------------
    def on_command(self, msg: Any) -> None:
        t = self.clock()
        self.guard.on_command(t)
        if self.guard_latched:
            self._cmd_after_trip = True
            if int(msg.mode) in MOTION_MODES:
                return  # only STOP / RETRACT / HOLD until the streams resume
            msg = copy.copy(msg)
            msg.spindle_on = False
        if int(msg.mode) == Mode.MOVE_TO:
            reason = self.check_target(np.asarray(msg.target_mm, dtype=float))
            if reason:
                self._refusal = (int(msg.seq), reason)
        self.ref.on_command(msg)

    def on_force(self, force_n: float, status: int) -> None:
        self.guard.on_force(self.clock(), force_n, status)

    def check_target(self, target: np.ndarray) -> str | None:
        """Why a MOVE_TO target cannot be reached with the tool vertical inside the joint limits
        (None when it can): inverse kinematics from the commanded joints."""
        key = (round(float(target[0]), 6), round(float(target[1]), 6), round(float(target[2]), 6))
        if key in self._ik_cache:
            return self._ik_cache[key]
        lo, hi = self.cfg.workspace_min_mm, self.cfg.workspace_max_mm
        if not all(lo[k] <= target[k] <= hi[k] for k in range(3)):
            return None  # the reference refuses it with the contract's message
        _, reason = self.solve(target, self.q_cmd)
        if len(self._ik_cache) > 1000:
            self._ik_cache.clear()
        self._ik_cache[key] = reason
        return reason

    def solve(self, target: np.ndarray, q_seed: np.ndarray) -> tuple[np.ndarray, str | None]:
        """Inverse kinematics of a tip position with the tool vertical: the joints, and None or
        why they are not a solution (a joint limit on the way, no convergence)."""
        q = np.asarray(q_seed, dtype=float).copy()
        shown = np.round(target, 3).tolist()
        for _ in range(self.cfg.ik_iterations):
            dq, err, _ = self._dls(q, target)
            if err < 1e-4:
                return q, None
            q = q + dq
            bad = self._beyond_limits(q)
            if bad:
                return q, f"target {shown} needs {bad}"
        return q, f"target {shown}: inverse kinematics did not converge"

    # --- the control step -----------------------------------------------------------------
    def step(self, dt: float, q_meas: np.ndarray) -> np.ndarray:
        """One driver period: advance the reference, track it; returns the joint target."""
        self.q_meas = np.asarray(q_meas, dtype=float)
        ref = self.ref
        p_before = np.array(ref.pos)
        ref.advance(dt)
        if self._refusal is not None and ref.seq_ack == self._refusal[0]:
            self._refuse(self._refusal[1])
            self._refusal = None
        self._check_guard()
        p_ref = np.array(ref.pos)
        moving = any(abs(v) > 1e-9 for v in ref.vel)
        dq, _, self.w_rel = self._dls(self.q_cmd, p_ref, moving)
        scale = self._velocity_scale(dq, dt)
        slow = 1.0
        if self.cfg.slow_below > 0 and self.w_rel < self._w_prev:  # only on the way in
            slow = min(1.0, self.w_rel / self.cfg.slow_below)
        self.speed_scale = min(scale, max(slow, 0.05))
        if self.speed_scale < 1.0:  # the reference slows with the joints: no run-away lag
            ref.pos = list(p_before + (p_ref - p_before) * self.speed_scale)
            ref.vel = [v * self.speed_scale for v in ref.vel]
            dq, _, _ = self._dls(self.q_cmd, np.array(ref.pos), moving)
            dq *= min(1.0, self._velocity_scale(dq, dt))
        q_new = self.q_cmd + dq
        reason = self._step_refusal(self.q_cmd, q_new)
        self._w_prev = self.w_rel
        if reason:
            self._refuse(reason)
        else:
            self.q_cmd = q_new
        p_cmd = self.kin.tip_mm(self.q_cmd)
        self.tracking_error_mm = float(np.linalg.norm(self.kin.tip_mm(self.q_meas) - p_cmd))
        if self.tracking_error_mm > self.cfg.tracking_bound_mm and ref.fault != Fault.DRIVE:
            self.drive_fault(
                f"tracking error {self.tracking_error_mm:.3f} mm over the "
                f"{self.cfg.tracking_bound_mm} mm bound"
            )
        return self.q_cmd.copy()

    def _dls(
        self, q: np.ndarray, p_target: np.ndarray, posture: bool = True
    ) -> tuple[np.ndarray, float, float]:
        """Weighted damped least squares toward the tip target with the axis down, plus the
        null-space pull toward home (only while the tip moves: a
        held arm keeps its joints still). Returns the joint step, the task error (mm, the axis's
        part weighted by ``axis_weight_mm``) and the manipulability relative to home's."""
        c, kin = self.cfg, self.kin
        p, a, jt, jl = kin.jacobians(q)
        e = np.concatenate([p_target - p, c.axis_weight_mm * (DOWN - a)])
        jac = np.vstack([jt, c.axis_weight_mm * jl])
        winv = 1.0 / kin.weights
        w_rel = kin.manipulability(jt) / self.w_home
        lam2 = 0.0
        if w_rel < c.slow_below:
            lam2 = (c.damping_mm * (1.0 - w_rel / c.slow_below)) ** 2
        jw = jac * winv
        # One solve gives the task step and the (damped) projector onto the task space.
        x = np.linalg.solve(jw @ jac.T + (lam2 + 1e-9) * np.eye(6), np.column_stack([e, jac]))
        dq = jw.T @ x[:, 0]
        if posture and c.posture_gain > 0:
            null = np.eye(kin.dof) - jw.T @ x[:, 1:]
            dq += null @ ((self.home - q) * c.posture_gain / c.rate_hz)
        return dq, float(np.linalg.norm(e)), w_rel

    def _velocity_scale(self, dq: np.ndarray, dt: float) -> float:
        over = np.abs(dq) / (self.kin.max_velocity * self.cfg.joint_speed_fraction * dt)
        worst = float(over.max()) if over.size else 0.0
        return 1.0 if worst <= 1.0 else 1.0 / worst

    def _beyond_limits(self, q: np.ndarray) -> str | None:
        m, kin = self.cfg.joint_margin, self.kin
        for name, v, lo, hi in zip(kin.model.names, q, kin.lower, kin.upper):
            if v < lo + m:
                return f"{name} = {v:.4f} below its lower limit {lo:.4f} (margin {m})"
            if v > hi - m:
                return f"{name} = {v:.4f} above its upper limit {hi:.4f} (margin {m})"
        return None

    def _step_refusal(self, q_old: np.ndarray, q_new: np.ndarray) -> str | None:
        m, kin = self.cfg.joint_margin, self.kin
        for name, a, b, lo, hi in zip(kin.model.names, q_old, q_new, kin.lower, kin.upper):
            toward_lo = b < a and b < lo + m
            toward_hi = b > a and b > hi - m
            if toward_lo or toward_hi:
                side = "lower" if toward_lo else "upper"
                limit = lo if toward_lo else hi
                return f"joint limit: {name} would pass its {side} limit {limit:.4f} (at {b:.4f})"
        if self.w_rel < self.cfg.fault_below and self.w_rel < self._w_prev:
            return (
                f"singular configuration: manipulability {self.w_rel:.3f} of the home "
                f"posture's (bound {self.cfg.fault_below})"
            )
        return None

    # --- faults ---------------------------------------------------------------------------
    def _hold_reference(self) -> None:
        ref = self.ref
        ref.pos = [float(v) for v in self.kin.tip_mm(self.q_cmd)]
        ref.vel = [0.0, 0.0, 0.0]
        ref.target = list(ref.pos)
        ref.mode = Mode.STOP

    def _refuse(self, message: str) -> None:
        self._hold_reference()
        self.ref.fault, self.ref.fault_message = Fault.WORKSPACE, message

    def drive_fault(self, message: str) -> None:
        """Brake, drop the spindle, take no commands until ``clear_drive_fault``."""
        self._hold_reference()
        self.ref.set_fault(Fault.DRIVE, message)

    def clear_drive_fault(self) -> None:
        self.ref.clear_fault()

    def resync(self, q_meas: np.ndarray) -> None:
        """Take the measured joints as the commanded ones (after the driver came back)."""
        self.q_cmd = np.asarray(q_meas, dtype=float).copy()
        self._hold_reference()

    def _check_guard(self) -> None:
        t, ref = self.clock(), self.ref
        tip_z = float(self.kin.tip_mm(self.q_meas)[2])
        if self.guard_latched:
            fresh = self.guard.check(t, tip_z_mm=tip_z, moving_down=True, spindle_on=True)
            if fresh is None and self._cmd_after_trip:
                self.guard_latched = False
                ref.fault, ref.fault_message = Fault.NONE, ""
            return
        moving_down = ref.vel[2] < -1e-6 or (ref.mode == Mode.VELOCITY and ref.cmd_velocity[2] < 0)
        reason = self.guard.check(
            t, tip_z_mm=tip_z, moving_down=moving_down, spindle_on=bool(ref.spindle_cmd)
        )
        if reason is None:
            return
        self._hold_reference()
        ref.spindle_cmd = False
        code = Fault.COMMAND_TIMEOUT if "ARM_COMMAND" in reason else Fault.DRIVE
        ref.fault, ref.fault_message = code, f"arm guard: {reason}"
        self.guard_latched, self._cmd_after_trip = True, False

    # --- outputs --------------------------------------------------------------------------
    @property
    def spindle_on(self) -> bool:
        return bool(self.ref.spindle_cmd)

    def state(self, qd_meas: np.ndarray | None = None) -> dict[str, Any]:
        """The ARM_STATE fields, from forward kinematics of the measured joints."""
        p, _, jt, _ = self.kin.jacobians(self.q_meas)
        vel = jt @ qd_meas if qd_meas is not None else np.zeros(3)
        ref = self.ref
        off = float(np.linalg.norm(p - np.array(ref.pos)))
        return {
            "seq_ack": int(ref.seq_ack),
            "tip_mm": [float(v) for v in p],
            "tip_velocity_mm_s": [float(v) for v in vel],
            "mode": int(ref.mode),
            "moving": bool(ref.moving or off > self.cfg.settled_mm),
            "spindle_on": self.spindle_on,
            "fault": int(ref.fault),
            "fault_message": str(ref.fault_message),
        }

    def axis_tilt_deg(self, q: np.ndarray | None = None) -> float:
        _, a = self.kin.tip_and_axis(self.q_meas if q is None else q)
        return math.degrees(math.acos(max(-1.0, min(1.0, float(-a[2])))))
