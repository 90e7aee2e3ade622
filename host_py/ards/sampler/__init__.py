"""The force sampler (runs on the Raspberry Pi): load cell -> ADC -> FORCE at 128 samples/s.

Sources (``ards.sampler.source.Source``): the ADS1115 on I2C through an ``smbus2.SMBus``-like
object (``Ads1115Source``), a CAN sensor node speaking firmware_proto through a python-can bus
(``CanSource``), and ``sim``: the ADS1115 source reading the register-level emulator of
``sim_devices.devices.ads1115`` driven by a deterministic staircase
(``sim_devices.devices.force_waveform``).

Every conversion exactly once, although the chip's rate is up to 10 % off nominal
----------------------------------------------------------------------------------------
Polling the conversion register cannot tell a repeated value from a new one, and sleeping
1/128 s between reads drifts against the chip's own oscillator (reads twice when the chip is
slow, misses when it is fast). The sampler therefore runs the ADS1115 in continuous mode with
its ALERT/RDY pin as conversion-ready (Hi_thresh MSB 1, Lo_thresh MSB 0, COMP_QUE 00) wired to
a GPIO line (libgpiod, ``ards.sampler.gpio``): each falling edge is one conversion, and each is
answered by one read of the conversion register. The kernel timestamps and queues the edges, so
a late loop still knows how many conversions passed: edges that merged into one read are counted
as lost (seq jumps, STATUS_GAP_BEFORE), never read twice. Without the pin (``ready = "poll"``)
the fallback is single-shot mode with OS-bit polling: exactly once by construction, but the rate
is below nominal by the I2C and polling overhead.

Each sample is timestamped when it is read (``utime_sample``); the rate is measured from those
timestamps and the sequence numbers, never assumed. ``force_n = (volts - offset) / sensitivity -
tare``; ``seq`` counts conversions, so a gap is a loss.

Two runtimes, one core (``Sampler``): ``poll()`` reads what is due now and publishes; the
lockstep runtime calls ``step_until(t, set_clock)`` with its simulated clock; ``run()`` is the
real-time loop of ``ards sampler``. Nothing sleeps when stepped.
"""

from __future__ import annotations

from ards.sampler.ads1115 import Ads1115Source
from ards.sampler.can_source import CanSource
from ards.sampler.config import SamplerConfig
from ards.sampler.core import Sampler
from ards.sampler.source import Reading, Source

__all__ = ["Ads1115Source", "CanSource", "Reading", "Sampler", "SamplerConfig", "Source"]
