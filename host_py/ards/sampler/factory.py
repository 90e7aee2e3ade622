"""Build a sampler source from its configuration (the CLI and tests use this)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any

from ards.sampler.ads1115 import Ads1115Source
from ards.sampler.can_source import CanSource
from ards.sampler.config import SamplerConfig
from ards.sampler.source import Source

# ``--source sim`` reaches the emulated chip through this entry-point group, which the
# simulator's distribution fills (pyproject.toml): the Pi's package never imports sim_devices.
EMULATOR_GROUP = "ards.sampler.emulators"


def load_emulator(name: str) -> Callable[..., Any]:
    """The emulator factory registered as ``name`` (``ads1115``: an SMBus-like chip on the
    staircase input, see sim_devices.devices.force_waveform.sampler_chip)."""
    found = entry_points(group=EMULATOR_GROUP, name=name)
    if not found:
        raise ValueError(
            f"--source sim: no {name!r} emulator in entry points {EMULATOR_GROUP!r} "
            "(the simulator, sim_devices, is not installed here)"
        )
    factory: Callable[..., Any] = next(iter(found)).load()
    return factory


@dataclass
class SimOptions:
    """``--source sim``: the emulated ADS1115 and its staircase input."""

    osc_error: float = 0.0  # the emulated oscillator's error, fraction
    noise_v_rms: float = 0.0
    step_s: float = 0.25
    max_force_n: float = 1.0
    faults: list[tuple[str, float, float | None]] = field(default_factory=list)  # kind, at, for


def parse_faults(text: str) -> list[tuple[str, float, float | None]]:
    """``"nack@1.0+0.3,lockup@2.5,reset@3"``: kind @ seconds after start [+ duration]."""
    out: list[tuple[str, float, float | None]] = []
    for item in filter(None, (p.strip() for p in text.split(","))):
        try:
            kind, when = item.split("@", 1)
            at, _, dur = when.partition("+")
            out.append((kind.strip(), float(at), float(dur) if dur else None))
        except ValueError:
            raise ValueError(f"fault {item!r}: expected KIND@SECONDS[+DURATION]") from None
    return out


def build_source(
    config: SamplerConfig,
    clock: Callable[[], float] = time.monotonic,
    sim: SimOptions | None = None,
    sleep: Callable[[float], None] = time.sleep,
) -> tuple[Source, object | None]:
    """(source, emulator or None). The emulator is returned for ``sim`` so callers can read
    its ground-truth statistics."""
    common: dict[str, Any] = {"clock": clock, "stuck_seconds": config.stuck_seconds}
    if config.source == "sim":
        sim = sim or SimOptions()
        chip = load_emulator("ads1115")(
            clock,
            osc_error=sim.osc_error,
            noise_v_rms=sim.noise_v_rms,
            sensitivity_v_per_n=config.sensitivity,
            offset_v=config.offset,
            step_s=sim.step_s,
            max_force_n=sim.max_force_n,
            wired_mux=config.input,
            sleep=sleep,
            faults=sim.faults,
        )
        source: Source = Ads1115Source(
            chip,
            address=config.address,
            input=config.input,
            gain=config.gain,
            rate=config.rate,
            ready=config.ready,
            rdy=chip.rdy if config.ready == "rdy" else None,
            sleep=sleep,
            name="sim",
            **common,
        )
        return source, chip
    if config.source == "ads1115":
        import smbus2

        from ards.sampler.gpio import GpiodRdyLine

        try:
            bus = smbus2.SMBus(config.i2c_bus)
        except (OSError, FileNotFoundError) as exc:
            raise RuntimeError(
                f"cannot open /dev/i2c-{config.i2c_bus}: {exc} (is I2C enabled? see deploy/pi)"
            ) from None
        rdy = GpiodRdyLine(config.gpio_chip, config.gpio_line) if config.ready == "rdy" else None
        return Ads1115Source(
            bus,
            address=config.address,
            input=config.input,
            gain=config.gain,
            rate=config.rate,
            ready=config.ready,
            rdy=rdy,
            sleep=sleep,
            **common,
        ), None
    if config.source == "uart":
        return _uart_source(config, clock), None
    import can

    from ards.sampler.can_bus import open_can_bus

    def open_bus() -> can.BusABC:
        extra = {"port": config.can_port} if config.can_port else {}
        return open_can_bus(config.can_interface, config.can_channel, **extra)

    try:
        open_bus().shutdown()  # fail early with a clear reason
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise RuntimeError(
            f"cannot open CAN {config.can_interface}:{config.can_channel}: {exc}"
        ) from None
    return CanSource(
        open_bus, node_id=config.can_node, rate=config.rate, gain=config.gain, clock=clock
    ), None


def _uart_source(config: SamplerConfig, clock: Callable[[], float]) -> Source:
    from ards.sampler.node_source import LinkError
    from ards.sampler.uart_source import SerialLink, UartSource

    probe = SerialLink(config.serial, config.serial_baud)
    try:
        probe.open()  # fail early with a clear reason
    except LinkError as exc:
        raise RuntimeError(f"cannot open serial port {config.serial}: {exc}") from None
    except ImportError:
        raise RuntimeError("--source uart needs pyserial: pip install 'ards[uart]'") from None
    probe.close()
    return UartSource(
        config.serial, baudrate=config.serial_baud, node_id=config.can_node, rate=config.rate,
        gain=config.gain, clock=clock,
    )  # fmt: skip
