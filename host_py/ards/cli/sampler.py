"""``ards sampler`` (also ``ards-sampler``): the force sampler process.

Reads the load cell through an ADS1115 on I2C, a sensor node on CAN or on a serial port
(``--source uart --serial PORT``: Transport 2 of firmware_proto/PROTOCOL.md), or the built-in
emulator (``--source sim``: an emulated ADS1115 fed by the staircase of
``sim_devices.devices.force_waveform``, for tests and dry runs), publishes FORCE per sample and
SAMPLER_STATUS at 1 Hz, and obeys SAMPLER_COMMAND. Settings come from ``--config`` (TOML, the
same keys with underscores) and are overridden by the options given. SIGTERM or SIGINT stop it
cleanly.
"""

from __future__ import annotations

import argparse
import logging
import signal
import time
from dataclasses import fields
from typing import Any

from ards.cli import CliError
from ards.cli.output import JSON_PARENT, emit
from ards.config import ConfigError, from_mapping, load_toml, to_mapping
from ards.lcm_bus import Bus, add_lcm_arguments
from ards.realtime import set_realtime
from ards.sampler.config import (
    ADS1115_GAINS,
    ADS1115_INPUTS,
    READY_MODES,
    SOURCES,
    SamplerConfig,
)
from ards.sampler.core import Sampler
from ards.sampler.factory import SimOptions, build_source, parse_faults
from ards.sampler.node_source import NodeSource
from ards.sampler.shunt import GpiodShuntLine

log = logging.getLogger(__name__)


def i2c_address(text: str) -> int:
    """``--address``: an I2C address, in hex (0x48) or decimal (72)."""
    try:
        return int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid i2c address value: {text!r} (e.g. 0x48)"
        ) from None


# Options that map onto SamplerConfig fields (default None: "not given, keep the config's").
CONFIG_OPTIONS: dict[str, dict[str, Any]] = {
    "source": {"choices": SOURCES, "help": "where the readings come from (default ads1115)"},
    "i2c_bus": {"type": int, "help": "I2C bus number, /dev/i2c-N (default 1)"},
    "address": {"type": i2c_address, "help": "ADS1115 I2C address, 0x48..0x4b (default 0x48)"},
    "rate": {"type": float, "help": "samples per second (default 128)"},
    "input": {"choices": ADS1115_INPUTS, "help": "ADS1115 input mux (default AIN0-AIN1)"},
    "gain": {
        "type": float,
        "choices": ADS1115_GAINS,
        "help": "ADC full scale, V (default 4.096)",
    },
    "ready": {"choices": READY_MODES, "help": "conversion-ready: rdy (ALERT/RDY) or poll"},
    "gpio_chip": {"help": "GPIO chip of the ALERT/RDY line (default /dev/gpiochip0)"},
    "gpio_line": {"type": int, "help": "GPIO line offset of ALERT/RDY (default 17)"},
    "sensitivity": {"type": float, "help": "load cell sensitivity at the ADC, V/N (default 0.5)"},
    "shunt_n": {"type": float, "help": "the shunt resistor's certified step, N (default 0.5)"},
    "shunt_gpio_line": {
        "type": int,
        "help": "GPIO line that switches the shunt resistor in (default -1: not wired)",
    },
    "offset": {"type": float, "help": "ADC input voltage at zero force, V (default 0.2)"},
    "can_interface": {"help": "python-can interface (default socketcan)"},
    "can_channel": {"help": "python-can channel (default can0)"},
    "can_node": {"type": int, "help": "sensor node id, CAN or UART (default 1)"},
    "can_port": {"type": int, "help": "udp_multicast only: UDP port (default 0: python-can's)"},
    "serial": {"help": "--source uart: the node's serial port (default /dev/ttyUSB0)"},
    "serial_baud": {"type": int, "help": "--source uart: baud rate (default 115200)"},
    "stuck_seconds": {"type": float, "help": "report a value unchanged this long (default 2)"},
    "realtime_priority": {
        "type": int,
        "help": "SCHED_FIFO priority 1..99 for this process (default 0: normal scheduling)",
    },
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sampler",
        parents=[JSON_PARENT],
        help="the force sampler: ADS1115 / CAN or UART node / emulator -> FORCE, SAMPLER_STATUS",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", help="TOML file with the same keys (e.g. /etc/ards/sampler.toml)")
    for name, kw in CONFIG_OPTIONS.items():
        p.add_argument("--" + name.replace("_", "-"), dest=name, default=None, **kw)
    add_lcm_arguments(p)
    p.add_argument("--duration", type=float, help="stop after this many seconds (for tests)")
    sim = p.add_argument_group("--source sim (the emulated ADS1115)")
    sim.add_argument("--sim-osc-error", type=float, default=0.0, help="oscillator error, 0.05=+5%%")
    sim.add_argument("--sim-noise", type=float, default=0.0, help="load cell noise, V rms")
    sim.add_argument("--sim-step", type=float, default=0.25, help="staircase step, s")
    sim.add_argument("--sim-max-force", type=float, default=1.0, help="staircase top, N")
    sim.add_argument(
        "--sim-faults",
        default="",
        help="faults, KIND@S[+DURATION] after start, comma-separated; kinds: "
        "nack, stuck, lockup (until a general call reset without +DURATION), reset",
    )
    p.set_defaults(func=run)


def load_config(args: argparse.Namespace) -> SamplerConfig:
    base = load_toml(SamplerConfig, args.config)
    given = {
        f.name: getattr(args, f.name) for f in fields(SamplerConfig) if f.name in CONFIG_OPTIONS
    }
    overrides = {k: v for k, v in given.items() if v is not None}
    try:
        return from_mapping(SamplerConfig, {**to_mapping(base), **overrides})
    except ConfigError as exc:
        raise ConfigError(f"option {exc}") from None


def run(args: argparse.Namespace) -> int:
    config = load_config(args)
    if args.duration is not None and args.duration <= 0:
        raise CliError(f"--duration {args.duration}: must be > 0")
    if not -0.2 <= args.sim_osc_error <= 0.2:
        raise CliError(f"--sim-osc-error {args.sim_osc_error}: expected a fraction in -0.2..0.2")
    try:
        sim = SimOptions(
            osc_error=args.sim_osc_error,
            noise_v_rms=args.sim_noise,
            step_s=args.sim_step,
            max_force_n=args.sim_max_force,
            faults=parse_faults(args.sim_faults),
        )
        source, chip = build_source(config, time.monotonic, sim)
    except (RuntimeError, ValueError) as exc:
        raise CliError(str(exc)) from None
    if config.realtime_priority:
        set_realtime(config.realtime_priority, "sampler")
    bus = Bus.from_args(args, clock=time.monotonic, key_file=config.key_file)
    shunt = None
    if config.shunt_gpio_line >= 0:
        try:
            shunt = GpiodShuntLine(config.gpio_chip, config.shunt_gpio_line)
        except RuntimeError as exc:
            raise CliError(str(exc)) from None
    sampler = Sampler(source, bus, config, clock=time.monotonic, shunt=shunt)

    stop = {"flag": False}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def progress(s: Sampler) -> None:
        state, why = s.state()
        log.info(
            "%d samples, %.2f /s, %d lost, %d errors, state %s%s | %s",
            s.counters.samples_total,
            s.rate_measured_hz(),
            s.counters.drops_total,
            s.source.errors,
            state,
            f" ({why})" if why else "",
            bus.auth_note(),
        )

    log.info(
        "source %s, %g /s, LCM %s, %s", config.source, config.rate, args.lcm_url, bus.auth_note()
    )
    sampler.run(args.duration, lambda: stop["flag"], progress)
    progress(sampler)
    summary = sampler.summary()
    summary["cpu_s"] = time.process_time()
    if isinstance(source, NodeSource):
        summary["node"] = {
            "resets": source.node_resets,
            "decode_errors": source.decode_errors,
            "ignored_samples": source.ignored_samples,
        }
    if chip is not None:
        st = chip.stats  # type: ignore[attr-defined]
        summary["emulator"] = {
            "true_rate_hz": chip.true_rate_hz,  # type: ignore[attr-defined]
            "produced": st.produced,
            "reads": st.reads,
            "duplicate_reads": st.duplicate_reads,
            "missed": st.missed,
            "first_read": st.first_read,
            "last_read": st.last_read,
        }
    emit(args, summary)
    return 0
