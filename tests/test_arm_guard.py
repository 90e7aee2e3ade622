"""The arm-side guard on its own: each trigger, each exemption, the latch and its release, and its
config's errors."""

from __future__ import annotations

import math

import pytest
from ards import arm_guard
from ards.arm_guard import ArmGuard, ArmGuardConfig
from ards.channels import message_class
from ards.config import ConfigError, from_mapping

PERIOD = 1 / 128
SILENCE = 3 * PERIOD  # 23.4 ms


def fed(t_end: float = 1.0, *, force: float = 0.1) -> ArmGuard:
    """A guard that had FORCE at 128 Hz and a command every 0.2 s up to t_end."""
    g = ArmGuard(ArmGuardConfig())
    k = 0
    while k * PERIOD <= t_end:
        g.on_force(k * PERIOD, force, 0)
        k += 1
    for i in range(int(t_end / 0.2) + 1):
        g.on_command(i * 0.2, seq=1)
    return g


LOW = {"tip_z_mm": 0.2}  # below the 1 mm safe height
HIGH = {"tip_z_mm": 3.0}


def test_all_well_while_pressing() -> None:
    g = fed(1.0)
    assert g.check(1.0 + PERIOD, moving_down=True, spindle_on=True, **LOW) is None
    assert g.tripped is None and g.trips == 0


@pytest.mark.parametrize(
    ("moving_down", "spindle_on", "doing"),
    [(True, False, "moved down"), (False, True, "spindle ran"), (True, True, "spindle ran")],
)
def test_silent_force_stops_a_descent_or_a_running_spindle(
    moving_down: bool, spindle_on: bool, doing: str
) -> None:
    g = fed(1.0)
    last = g.last_force_t
    assert last is not None
    assert (
        g.check(last + SILENCE - 1e-4, moving_down=moving_down, spindle_on=spindle_on, **HIGH)
        is None
    )
    reason = g.check(last + SILENCE + 1e-3, moving_down=moving_down, spindle_on=spindle_on, **HIGH)
    assert reason is not None and "no FORCE sample for 24 ms" in reason and doing in reason
    assert "3 periods of 7.8 ms" in reason and reason.startswith("arm guard stop")


def test_silent_force_is_no_stop_for_an_arm_at_rest_or_rising_with_the_spindle_off() -> None:
    g = fed(1.0)
    assert g.check(5.0, moving_down=False, spindle_on=False, **HIGH) is None


def test_no_force_ever_is_a_stop_once_the_arm_would_descend() -> None:
    g = ArmGuard()
    g.on_command(0.0, seq=1)
    assert g.check(0.01, moving_down=False, spindle_on=False, **HIGH) is None
    reason = g.check(0.02, moving_down=True, spindle_on=False, **HIGH)
    assert reason is not None and "no FORCE sample yet" in reason


@pytest.mark.parametrize(
    ("force", "status", "what"),
    [
        (2.5, 0, "+2.500 N over the arm's hard limit of 2 N"),
        (-2.1, 0, "-2.100 N over"),
        (math.nan, 0, "not a number"),
        (math.inf, 0, "not a number"),
        (0.3, arm_guard.STATUS_SATURATED, "saturated"),
    ],
)
def test_a_bad_sample_stops_while_cutting(force: float, status: int, what: str) -> None:
    g = fed(1.0)
    g.on_force(1.001, force, status)
    reason = g.check(1.002, moving_down=False, spindle_on=True, **HIGH)
    assert reason is not None and what in reason and "spindle ran" in reason


def test_a_short_spike_between_two_checks_is_not_missed() -> None:
    g = fed(1.0)
    g.on_force(1.001, 3.0, 0)
    g.on_force(1.009, 0.1, 0)  # good again before the arm's next step
    reason = g.check(1.010, moving_down=True, spindle_on=False, **LOW)
    assert reason is not None and "+3.000 N" in reason


def test_over_limit_while_rising_with_the_spindle_off_is_no_stop_but_is_remembered() -> None:
    g = fed(1.0)
    g.on_force(1.001, 2.5, 0)  # e.g. pulling free of a jam
    assert g.check(1.002, moving_down=False, spindle_on=False, **LOW) is None
    # ... and still over the limit when something would start descending: stop.
    reason = g.check(1.005, moving_down=True, spindle_on=False, **LOW)
    assert reason is not None and "+2.500 N" in reason
    g2 = fed(1.0)
    g2.on_force(1.001, 2.5, 0)
    assert g2.check(1.002, moving_down=False, spindle_on=False, **LOW) is None
    g2.on_force(1.009, 0.2, 0)
    assert g2.check(1.010, moving_down=True, spindle_on=False, **LOW) is None


def test_the_saturated_constant_is_the_wire_one() -> None:
    assert arm_guard.STATUS_SATURATED == message_class("force_sample_t").STATUS_SATURATED


def test_no_command_below_the_safe_height_stops_in_any_mode() -> None:
    g = fed(1.0)  # last command at 1.0 s
    for k in range(1, 200):
        g.on_force(1.0 + k * PERIOD, 0.0, 0)
    still = {"moving_down": False, "spindle_on": False}
    assert g.check(1.49, **still, **LOW) is None
    reason = g.check(1.51, **still, **LOW)
    assert reason is not None
    assert "no ARM_COMMAND for 0.51 s (limit 0.5 s)" in reason
    assert "z = 0.200 mm, below the safe height of 1 mm" in reason


def test_no_command_above_the_safe_height_is_no_stop() -> None:
    g = fed(1.0)
    for k in range(1, 2000):
        g.on_force(1.0 + k * PERIOD, 0.0, 0)
    assert g.check(15.0, moving_down=False, spindle_on=False, **HIGH) is None
    assert g.check(15.0, moving_down=False, spindle_on=False, tip_z_mm=1.0) is None
    assert g.check(15.0, moving_down=False, spindle_on=False, tip_z_mm=math.nan) is not None


def test_the_stop_latches_until_fresh_force_and_a_new_command() -> None:
    g = fed(1.0)  # seq 1 in effect
    g.on_force(1.001, 2.5, 0)
    reason = g.check(1.002, moving_down=True, spindle_on=True, **LOW)
    assert reason is not None
    g.on_force(1.009, 0.1, 0)
    # Latched: the same reason at every check, though the force is good again.
    assert g.check(1.010, moving_down=False, spindle_on=False, **LOW) == reason
    # A re-sent copy of the command in effect (a keep-alive) does not release it ...
    g.on_command(1.011, seq=1)
    assert g.check(1.012, moving_down=False, spindle_on=False, **LOW) == reason
    # ... a new command with FORCE fresh does.
    g.on_command(1.013, seq=2)
    assert g.tripped is None
    assert g.check(1.014, moving_down=True, spindle_on=False, **LOW) is None
    assert g.trips == 1


def test_no_release_while_force_is_silent_or_bad() -> None:
    g = fed(1.0)
    last = g.last_force_t
    assert last is not None
    assert g.check(last + 0.05, moving_down=True, spindle_on=False, **LOW) is not None
    g.on_command(last + 0.06, seq=2)  # new, but FORCE is still silent
    assert g.tripped is not None
    g.on_force(last + 0.07, 2.4, 0)  # FORCE back, but over the limit
    g.on_command(last + 0.08, seq=3)
    assert g.tripped is not None
    g.on_force(last + 0.09, 0.1, 0)
    g.on_command(last + 0.10, seq=4)
    assert g.tripped is None


def test_without_seq_every_command_counts_as_new() -> None:
    g = fed(1.0)
    g.on_force(1.001, 2.5, 0)
    assert g.check(1.002, moving_down=True, spindle_on=False, **LOW) is not None
    g.on_force(1.009, 0.1, 0)
    g.on_command(1.010)
    assert g.tripped is None


def test_a_frozen_supervisor_waking_up_does_not_resume_its_press() -> None:
    g = fed(1.0)
    for k in range(1, 200):
        g.on_force(1.0 + k * PERIOD, 0.1, 0)
    assert g.check(1.6, moving_down=True, spindle_on=False, **LOW) is not None
    g.on_command(2.0, seq=1)  # its keep-alive: the press's MOVE_TO again
    assert g.check(2.01, moving_down=True, spindle_on=False, **LOW) is not None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"command_timeout_s": 0.0}, r"^command_timeout_s = 0.0: must be >= 1e-09$"),
        ({"force_silence_periods": -3}, r"^force_silence_periods = -3: must be >= 1e-09$"),
        ({"hard_limit_n": math.nan}, r"^hard_limit_n = nan: must be a finite number$"),
        ({"force_period_s": math.inf}, r"^force_period_s = inf: must be a finite number$"),
        ({"safe_height_mm": math.inf}, r"^safe_height_mm = inf: must be a finite number$"),
        ({"command_timeout_s": "0.5"}, r"^command_timeout_s = '0.5': expected float$"),
    ],
)
def test_config_errors_name_the_field_and_value(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        ArmGuardConfig(**kwargs)


def test_config_from_toml_data_names_the_section() -> None:
    with pytest.raises(ConfigError, match=r"^guard.command_timeout_s = -1: must be >= 1e-09$"):
        from_mapping(ArmGuardConfig, {"command_timeout_s": -1}, "guard")
    with pytest.raises(ConfigError, match=r"^guard.hard_limit = 2.0: unknown setting"):
        from_mapping(ArmGuardConfig, {"hard_limit": 2.0}, "guard")
    cfg = from_mapping(ArmGuardConfig, {"force_silence_periods": 128, "command_timeout_s": 1})
    assert cfg.force_silence_s == pytest.approx(1.0) and cfg.command_timeout_s == 1.0
