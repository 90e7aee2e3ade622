"""The load cell's shunt-calibration line: a known resistor switched across one bridge arm.

With the resistor in, the bridge reads as if a certified force (``shunt_n``, from the load
cell's calibration certificate) were added. The supervisor switches it in before a press or a
touch-off and checks that the step reads as certified: a gain error (a failing amplifier, a
sagging excitation) shows at once, and while the tip is in the air with the resistor in, a gain
that changes shows as a step too. On the Raspberry Pi the switch (a reed relay or an analogue
switch) is driven by a GPIO output through libgpiod; in simulation ``sim_devices.devices`` gives
the same interface.

The sampler flags every FORCE sample converted with the resistor in (STATUS_SHUNT) and the
conversions around a switch, which mix both states (STATUS_SWITCHING).
"""

from __future__ import annotations

from typing import Any, Protocol

# Conversions flagged STATUS_SWITCHING after a switch: the one in flight when the line moved,
# and one more for a conversion already finished but not yet read.
SWITCHING_SAMPLES = 2


class ShuntLine(Protocol):
    def set(self, on: bool) -> None:
        """Switch the shunt-calibration resistor in (True) or out (False)."""
        ...


class GpiodShuntLine:
    """The shunt switch on a GPIO output line via libgpiod v2 (active high)."""

    def __init__(self, chip_path: str, line: int, consumer: str = "ards-sampler-shunt") -> None:
        try:
            import gpiod
            from gpiod.line import Direction, Value
        except ImportError as exc:
            raise RuntimeError(
                "the shunt-calibration line needs the gpiod package (pip install 'ards[pi]'), "
                "or set shunt_gpio_line = -1 (no shunt line)"
            ) from exc
        self._line = line
        self._values = (Value.INACTIVE, Value.ACTIVE)
        settings = gpiod.LineSettings(direction=Direction.OUTPUT, output_value=Value.INACTIVE)
        try:
            self._request: Any = gpiod.request_lines(
                chip_path, consumer=consumer, config={line: settings}
            )
        except OSError as exc:
            raise RuntimeError(f"cannot request GPIO line {line} on {chip_path}: {exc}") from exc

    def set(self, on: bool) -> None:
        self._request.set_value(self._line, self._values[bool(on)])

    def close(self) -> None:
        self.set(False)
        self._request.release()
