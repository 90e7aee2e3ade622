"""The one place that sends ARM_COMMAND, with the floor guard.

Every command the supervisor gives the arm goes through ``ArmLink``. A move_to target below the
current floor (the touch-off limit before the surface is known, the planner's floor after) or a
non-finite one is refused: nothing is sent and ``FloorViolation`` is raised, which the supervisor
turns into a safety stop. The last command is re-sent every ``keepalive_s`` so an arm with a
command timeout keeps holding it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from ards import channels
from ards.channels import message_class
from ards.lcm_bus import Bus

ArmCommand = message_class("arm_command_t")
ArmState = message_class("arm_state_t")

FloorFn = Callable[[float, float], float]


class FloorViolation(RuntimeError):
    """A target below the floor (or not finite) was about to be sent; it was not."""


class ArmLink:
    def __init__(
        self, bus: Bus, clock: Callable[[], float], floor: FloorFn, keepalive_s: float = 0.2
    ) -> None:
        self.bus = bus
        self.clock = clock
        self.floor = floor
        self.keepalive_s = keepalive_s
        self.seq = 0
        self.state: Any = None  # latest arm_state_t
        self.state_time: float | None = None
        self.last: Any = None  # latest arm_command_t sent
        self.last_sent = -math.inf
        self.seq_sent_at = -math.inf  # when the latest seq was first sent (not a keep-alive)
        self.target: tuple[float, float, float] | None = None
        self.spindle_on = False

    # --- state ------------------------------------------------------------------------------
    def on_state(self, msg: Any) -> None:
        self.state = msg
        self.state_time = self.clock()

    @property
    def tip(self) -> tuple[float, float, float]:
        if self.state is None:
            return (math.nan, math.nan, math.nan)
        t = self.state.tip_mm
        return (float(t[0]), float(t[1]), float(t[2]))

    def tip_now(self) -> tuple[float, float, float]:
        """The tip extrapolated from the latest state by its reported velocity (the state is up
        to one ARM_STATE period old; a touch-off wants the z at the force sample's moment)."""
        x, y, z = self.tip
        if self.state is None or self.state_time is None:
            return (x, y, z)
        dt = min(max(self.clock() - self.state_time, 0.0), 0.05)
        v = self.state.tip_velocity_mm_s
        return (x + v[0] * dt, y + v[1] * dt, z + v[2] * dt)

    def distance_to(self, p: Sequence[float]) -> float:
        return math.dist(self.tip, p)

    def acknowledged(self) -> bool:
        return self.state is not None and self.state.seq_ack >= self.seq

    def unacknowledged_s(self, now: float) -> float:
        """How long the latest command has waited for ARM_STATE to acknowledge it (0: taken)."""
        if self.seq == 0 or self.acknowledged():
            return 0.0
        return now - self.seq_sent_at

    def arrived(self, target: Sequence[float], tol_mm: float) -> bool:
        """The arm took the latest command, is at rest, and its tip is within tol of target."""
        return self.acknowledged() and not self.state.moving and self.distance_to(target) <= tol_mm

    # --- commands ---------------------------------------------------------------------------
    def _send(
        self,
        mode: int,
        target: Sequence[float] = (0.0, 0.0, 0.0),
        max_speed: float = 0.0,
        spindle: bool = False,
    ) -> int:
        msg = ArmCommand()
        self.seq += 1
        msg.utime = int(self.clock() * 1e6)
        msg.seq = self.seq
        msg.mode = mode
        msg.target_mm = [float(v) for v in target]
        msg.velocity_mm_s = [0.0, 0.0, 0.0]
        msg.max_speed_mm_s = float(max_speed)
        msg.spindle_on = bool(spindle)
        self.bus.publish(channels.ARM_COMMAND, msg)
        self.last = msg
        self.last_sent = self.seq_sent_at = self.clock()
        self.spindle_on = bool(spindle)
        return self.seq

    def move_to(self, target: Sequence[float], max_speed: float, spindle: bool = False) -> int:
        x, y, z = (float(v) for v in target)
        if not all(math.isfinite(v) for v in (x, y, z, max_speed)) or max_speed <= 0:
            raise FloorViolation(f"refused move_to {target!r} at {max_speed!r} mm/s: not finite")
        floor = self.floor(x, y)
        if z < floor - 1e-9:
            raise FloorViolation(
                f"refused move_to ({x:.3f}, {y:.3f}, {z:.3f}) mm: below the floor {floor:.3f} mm"
            )
        self.target = (x, y, z)
        return self._send(ArmCommand.MODE_MOVE_TO, (x, y, z), max_speed, spindle)

    def stop(self) -> int:
        """Decelerate at once and hold; the spindle is switched off."""
        self.target = None
        return self._send(ArmCommand.MODE_STOP, self.tip if self.state else (0, 0, 0))

    def retract(self) -> int:
        """Stop, then straight up to the arm's safe height; spindle off."""
        self.target = None
        return self._send(ArmCommand.MODE_RETRACT, self.tip if self.state else (0, 0, 0))

    def keepalive(self) -> None:
        if self.last is not None and self.clock() - self.last_sent >= self.keepalive_s:
            msg = self.last
            msg.utime = int(self.clock() * 1e6)
            self.bus.publish(channels.ARM_COMMAND, msg)  # same seq: the same command again
            self.last_sent = self.clock()
