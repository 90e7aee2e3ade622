"""The sampler's settings: one dataclass, from a TOML file (/etc/ards/sampler.toml on the Pi)
and/or the command line, which uses the same names (``--i2c-bus`` is ``i2c_bus``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ards.config import ConfigError

SOURCES = ("ads1115", "can", "uart", "sim")
ADS1115_RATES = (8, 16, 32, 64, 128, 250, 475, 860)
ADS1115_GAINS = (6.144, 4.096, 2.048, 1.024, 0.512, 0.256)
ADS1115_INPUTS = (
    "AIN0-AIN1", "AIN0-AIN3", "AIN1-AIN3", "AIN2-AIN3", "AIN0", "AIN1", "AIN2", "AIN3",
)  # fmt: skip
READY_MODES = ("rdy", "poll")


@dataclass
class SamplerConfig:
    source: str = field(default="ads1115", metadata={"choices": SOURCES})
    # ADS1115 on I2C
    i2c_bus: int = field(default=1, metadata={"min": 0})
    address: int = field(default=0x48, metadata={"min": 0x48, "max": 0x4B, "format": hex})
    rate: float = field(default=128.0, metadata={"min": 1.0, "max": 1000.0})
    input: str = field(default="AIN0-AIN1", metadata={"choices": ADS1115_INPUTS})
    gain: float = field(default=4.096, metadata={"choices": ADS1115_GAINS})  # full scale, V
    # Conversion-ready: "rdy" = continuous mode + ALERT/RDY on a GPIO line (exactly once);
    # "poll" = single-shot with OS-bit polling (the fallback when ALERT/RDY is not wired).
    ready: str = field(default="rdy", metadata={"choices": READY_MODES})
    gpio_chip: str = "/dev/gpiochip0"
    gpio_line: int = field(default=17, metadata={"min": 0})  # BCM number of ALERT/RDY
    # Calibration: force_n = (volts - offset) / sensitivity - tare
    sensitivity: float = 0.5  # V/N
    offset: float = 0.2  # V at zero force
    # Shunt calibration: the certified force equivalent of the shunt resistor's step (the load
    # cell's certificate) and the GPIO output that switches it in; -1: no shunt line wired.
    shunt_n: float = field(default=0.5, metadata={"min": 0.0})
    shunt_gpio_line: int = field(default=-1, metadata={"min": -1})
    # Sensor node (firmware_proto): on CAN, or on a serial port (UART, Transport 2)
    can_interface: str = "socketcan"
    can_channel: str = "can0"
    can_node: int = field(default=1, metadata={"min": 1, "max": 127})
    can_port: int = field(default=0, metadata={"min": 0, "max": 65535})  # udp_multicast; 0: default
    serial: str = "/dev/ttyUSB0"  # the UART node's port (a USB serial adapter, or QEMU's pty)
    serial_baud: int = field(default=115200, metadata={"min": 1200, "max": 4_000_000})
    # Fault handling
    stuck_seconds: float = field(default=2.0, metadata={"min": 0.0})  # 0 disables the check
    tare_seconds: float = field(default=0.5, metadata={"min": 0.0})  # window averaged by tare
    status_period_s: float = field(default=1.0, metadata={"min": 0.01})
    # SCHED_FIFO priority for the sampler process (0 = normal scheduling). A late loop merges
    # conversions, so on a busy machine real-time priority is what keeps exactly-once.
    realtime_priority: int = field(default=0, metadata={"min": 0, "max": 99})
    # The rig's key for the authenticated channels (mode 0600); --key-file overrides it.
    key_file: str = ""

    def validate(self) -> None:
        if self.sensitivity == 0:
            raise ConfigError(f"sensitivity = {self.sensitivity!r}: must not be 0")
        if self.source in ("ads1115", "sim") and self.rate not in ADS1115_RATES:
            raise ConfigError(
                f"rate = {self.rate!r}: the ADS1115 converts at "
                + ", ".join(str(r) for r in ADS1115_RATES)
                + " samples/s"
            )
