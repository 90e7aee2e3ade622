"""The supervisor's side of the shunt-calibration gain check (see ards.sampler.shunt).

A wrong gain cannot be seen in the force alone: half the gain reads like a specimen half as
stiff. The load cell's shunt resistor adds a certified step, and the sampler takes that step
off again: with the gain right, switching the resistor in leaves the reading where it was.
With a gain g the reading moves by (g - 1) x the step, so before a touch or a press the check
sees a wrong gain; while the resistor stays in, a gain that changes moves the reading by
(1 - g) x (force + step), which the press cannot tell from a crack until it stops the arm and
switches the resistor out: the reading then moves by (1 - g) x the step.

``ShuntState`` follows what the sampler reports; ``GainCheckActivity``, a part of
``Supervisor``, switches the resistor and judges the readings for the touch-off and the press.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Generator
from typing import Any

from ards import channels
from ards.channels import message_class
from ards.lcm_bus import Bus
from ards.workflow.activity import Activity, ActivityError
from ards.workflow.moves import SupervisorBase

log = logging.getLogger("ards.workflow.supervisor")
ForceSample = message_class("force_sample_t")
SamplerCommand = message_class("sampler_command_t")

# Clean samples averaged for a level: 8 (62 ms at 128 /s) takes the noise to 0.7 mN.
LEVEL_SAMPLES = 8
# Re-checks in contact, each about 110 ms, before a force that will not hold still stops it.
REVERIFY_TRIES = 10


class ShuntState:
    """The sampler's shunt line as FORCE and SAMPLER_STATUS show it, and its switching."""

    def __init__(self, bus: Bus, clock: Callable[[], float]) -> None:
        self.bus = bus
        self.clock = clock
        self.shunt_n = 0.0  # the certified step (SAMPLER_STATUS); 0: no line
        self.commanded_in = False
        self._in: deque[float] = deque(maxlen=LEVEL_SAMPLES)  # shunt-in forces since switching
        self._out: deque[float] = deque(maxlen=LEVEL_SAMPLES)  # shunt-out forces since then

    @property
    def available(self) -> bool:
        return self.shunt_n > 0

    def on_status(self, msg: Any) -> None:
        self.shunt_n = float(msg.shunt_n) if msg.shunt_n > 0 else 0.0

    def on_force(self, msg: Any) -> bool:
        """Note a sample of the trusted source; False if its value is not a force (the
        resistor switched during its conversion)."""
        if msg.status & ForceSample.STATUS_SWITCHING:
            return False
        shunted = bool(msg.status & ForceSample.STATUS_SHUNT)
        if shunted == self.commanded_in:  # a sample of the state asked for
            (self._in if shunted else self._out).append(float(msg.force_n))
        return True

    def switch(self, on: bool) -> None:
        """Ask the sampler to switch the resistor in or out; the levels start anew."""
        self.commanded_in = on
        self._in.clear()
        self._out.clear()
        msg = SamplerCommand()
        msg.utime = int(self.clock() * 1e6)
        msg.command = SamplerCommand.COMMAND_SHUNT
        msg.arg = 1.0 if on else 0.0
        self.bus.publish(channels.SAMPLER_COMMAND, msg)

    def settled(self, n: int = LEVEL_SAMPLES) -> bool:
        """``n`` samples of the commanded state since the switch."""
        return len(self._in if self.commanded_in else self._out) >= n

    def level(self, n: int = LEVEL_SAMPLES) -> float:
        """The mean force of the last ``n`` samples of the commanded state."""
        vals = list(self._in if self.commanded_in else self._out)[-n:]
        return sum(vals) / len(vals) if vals else 0.0


def gain_of(move_n: float, shunt_n: float) -> float:
    """The gain a move of the reading at switching the resistor in implies (1: none)."""
    return 1.0 + move_n / shunt_n


class GainCheckActivity(SupervisorBase):
    """The gain check's waits and judgements, for the touch-off's and the press's activities."""

    shunt: ShuntState
    _no_shunt_noted: bool

    def _shunt_in(self, zero: float, what: str) -> Activity:
        """Switch the load cell's shunt resistor in and check that its certified step reads
        as certified (the sampler takes it off: the reading must stay at ``zero``)."""
        mode = self.cfg.safety.gain_check
        if mode == "off":
            return
        if not self.shunt.available:
            if mode == "required":
                raise ActivityError(
                    f'{what}: safety.gain_check = "required", but the sampler has no '
                    "shunt-calibration line (SAMPLER_STATUS shunt_n = 0)"
                )
            if not self._no_shunt_noted:
                log.warning(
                    "the sampler has no shunt-calibration line: touches and presses go "
                    "without a gain check"
                )
                self._no_shunt_noted = True
            return
        self.shunt.switch(True)
        deadline = self.now + 0.5
        while not self.shunt.settled():
            self._check_gain_in_air(self.force_n - zero, what)  # a large error: at once
            if self.now > deadline:
                raise ActivityError(f"{what}: the sampler did not switch the shunt resistor in")
            yield
        self._check_gain(self.shunt.level() - zero, what, "switched in")

    def _shunt_out(self) -> None:
        if self.shunt.commanded_in:
            self.shunt.switch(False)

    def _check_gain(self, move: float, what: str, when: str) -> None:
        """``move``: the reading's move at a switch of the resistor, as at switching it in."""
        tol, step = self.cfg.safety.gain_tolerance, self.shunt.shunt_n
        if abs(move) > tol * step:
            raise ActivityError(
                f"{what}: gain check failed: with the shunt resistor {when}, the reading "
                f"moved {move * 1e3:+.1f} mN for its certified {step:g} N step (a gain of "
                f"{gain_of(move, step):.3f}; tolerance {tol:.0%})"
            )

    def _check_gain_in_air(self, f: float, what: str) -> None:
        """With the resistor in and the tip in the air, a gain g reads (g - 1) x the step."""
        if self.shunt.commanded_in and f < -self.cfg.safety.gain_tolerance * self.shunt.shunt_n:
            self._check_gain(f, what, "in and the tip in the air")

    def _reverify_gain(self, what: str) -> Activity:
        """In contact, the arm stopping: switch the resistor out and in again. With a gain g
        the reading moves by (1 - g) x the step at the switch, whatever the force; the level
        out is compared with the mean of the levels in before and after it, so a force that
        still creeps (a cracked bridge settling, the flap relaxing) cancels to first order. A
        move beyond the tolerance is a gain error only while the force holds still (the two
        levels in agree within half the tolerance); until then the check is made again."""
        tol = self.cfg.safety.gain_tolerance * self.shunt.shunt_n
        yield from self._wait_still(what)
        for _ in range(REVERIFY_TRIES):
            before_in, out, after_in = yield from self._shunt_sandwich(what)
            move = (before_in + after_in) / 2 - out
            if abs(move) <= tol:
                return
            if abs(after_in - before_in) <= tol / 2:
                self._check_gain(move, what, "switched out in contact")
        raise ActivityError(
            f"{what}: the force did not hold still for the gain re-check "
            f"({REVERIFY_TRIES} tries after a fall of the reading)"
        )

    def _shunt_sandwich(self, what: str) -> Generator[None, None, tuple[float, float, float]]:
        """The levels with the resistor in, out, and in again (the resistor ends in)."""
        n = LEVEL_SAMPLES // 2
        levels = []
        for on in (False, True):
            yield from self._wait(
                lambda: self.shunt.settled(n), 0.5, f"{what}: the shunt resistor did not switch"
            )
            levels.append(self.shunt.level(n))
            self.shunt.switch(on)
        yield from self._wait(
            lambda: self.shunt.settled(n), 0.5, f"{what}: the shunt resistor did not switch"
        )
        levels.append(self.shunt.level(n))
        return levels[0], levels[1], levels[2]
