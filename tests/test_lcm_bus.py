"""The LCM layer: typed publish/subscribe, bad packets counted and skipped, clear open errors."""

from __future__ import annotations

import lcm
import pytest
from ards import channels
from ards.lcm_bus import Bus, LcmOpenError, open_lcm


def memq_bus(suffix: str = "") -> Bus:
    return Bus("memq://", suffix)


def test_typed_round_trip_with_suffix() -> None:
    bus = memq_bus("_x")
    got = []
    bus.subscribe(channels.FORCE, got.append)
    msg = channels.channel(channels.FORCE).msg_class()
    msg.seq = 9
    msg.force_n = 0.25
    bus.publish(channels.FORCE, msg)
    assert bus.drain() == 1
    assert got[0].seq == 9 and got[0].force_n == 0.25
    assert bus.stats.received[channels.FORCE] == 1


def test_wrong_type_and_unknown_channel_are_refused() -> None:
    bus = memq_bus()
    wrong = channels.channel(channels.ARM_STATE).msg_class()
    with pytest.raises(TypeError, match="FORCE carries force_sample_t"):
        bus.publish(channels.FORCE, wrong)
    with pytest.raises(KeyError, match="unknown LCM channel 'NOPE'"):
        bus.publish("NOPE", wrong)
    with pytest.raises(AttributeError):
        _ = channels.NOT_A_CHANNEL


def test_malformed_and_foreign_packets_are_counted_and_skipped() -> None:
    """Garbage is refused before decoding (not an envelope); a genuine envelope whose message
    is not of the channel's type is an undecodable packet."""
    bus = memq_bus("_m")
    got = []
    bus.subscribe(channels.FORCE, got.append)
    bus.lc.publish("FORCE_m", b"\x00\x01garbage")  # not an envelope: refused before decoding
    bus.lc.publish("FORCE_m", bus.auth.sign("FORCE_m", b"\x00\x01garbage"))  # too short
    foreign = channels.channel(channels.ARM_STATE).msg_class().encode()
    bus.lc.publish("FORCE_m", bus.auth.sign("FORCE_m", foreign))  # a valid packet of another type
    bus.publish(channels.FORCE, channels.channel(channels.FORCE).msg_class())
    bus.drain()
    assert len(got) == 1
    assert bus.stats.refused[channels.FORCE, "untagged"] == 1
    assert bus.stats.decode_errors[channels.FORCE] == 2
    assert "FORCE: 2" in bus.decode_error_report()


def test_open_failure_names_the_fix() -> None:
    with pytest.raises(LcmOpenError, match="cannot open LCM at 'bogus://x'"):
        open_lcm("bogus://x")


def test_registry_types_all_import() -> None:
    reg = channels.registry()
    assert channels.FORCE in reg and reg[channels.FORCE].rate_hz == 128.0
    for ch in reg.values():
        cls = ch.msg_class
        assert cls.__name__ == ch.type_name
        assert cls.decode(cls().encode()) is not None


def test_lcm_module_is_the_wheel() -> None:
    assert hasattr(lcm, "EventLog")
