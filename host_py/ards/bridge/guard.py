"""The arm-side guard (issue 14's second line of defence) as the bridge uses it.

``ards.arm_guard`` (the lead's module, one implementation for every bridge) is used when it is
installed; until it lands on main this minimal adapter implements the same interface, so the
bridge's code does not change when it does.
"""

from __future__ import annotations

from dataclasses import dataclass

try:
    from ards.arm_guard import ArmGuard, ArmGuardConfig  # type: ignore[import-not-found]
except ImportError:  # pragma: no cover - exercised until the shared guard lands

    @dataclass(frozen=True)
    class ArmGuardConfig:  # type: ignore[no-redef]
        force_silence_periods: float = 3.0  # FORCE silent for 3 nominal periods -> stop
        force_period_s: float = 1 / 128
        hard_limit_n: float = 2.0  # FORCE over this -> stop
        command_timeout_s: float = 0.5  # no ARM_COMMAND this long below the safe height -> stop
        safe_height_mm: float = 1.0  # task-frame z above which the command watchdog is off

    class ArmGuard:  # type: ignore[no-redef]
        def __init__(self, config: ArmGuardConfig) -> None:
            self.config = config
            self._force_t: float | None = None
            self._force_n = 0.0
            self._command_t: float | None = None

        def on_force(self, t: float, force_n: float, status: int) -> None:
            self._force_t, self._force_n = t, force_n

        def on_command(self, t: float) -> None:
            self._command_t = t

        def check(
            self, t: float, *, tip_z_mm: float, moving_down: bool, spindle_on: bool
        ) -> str | None:
            c = self.config
            if spindle_on or moving_down:
                silence = c.force_silence_periods * c.force_period_s
                if self._force_t is None or t - self._force_t > silence:
                    return f"FORCE silent for more than {silence * 1e3:.0f} ms"
                if not abs(self._force_n) <= c.hard_limit_n:  # NaN is over the limit too
                    return f"FORCE {self._force_n:.2f} N over the {c.hard_limit_n} N limit"
            if tip_z_mm < c.safe_height_mm and (
                self._command_t is None or t - self._command_t > c.command_timeout_s
            ):
                return f"no ARM_COMMAND for {c.command_timeout_s} s below the safe height"
            return None


__all__ = ["ArmGuard", "ArmGuardConfig"]
