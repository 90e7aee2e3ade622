"""Authenticated LCM streams (ards.auth in the Bus): keys, the envelope, and every protected
channel refusing forged, tampered, replayed, stale and untagged messages, counted per channel and
sender and never handed to a handler; the supervisor and the sim arm do not act on them."""

from __future__ import annotations

import dataclasses
import logging
import os
import stat
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import lcm
import pytest
from ards import auth, channels
from ards.auth import Authenticator, AuthError, load_key_file, read_log, write_key_file
from ards.cli import run as ards_run
from ards.lcm_bus import Bus
from ards.workflow import Phase
from fake_clock import FakeClock
from workflow_fakes import FakeEgg, FakeRig

PROTECTED = sorted(c.name for c in channels.registry().values() if c.authenticated)
SupervisorCommand = channels.message_class("supervisor_command_t")
SamplerCommand = channels.message_class("sampler_command_t")


def test_the_registry_marks_the_safety_relevant_streams() -> None:
    safety = {
        "ARM_COMMAND", "ARM_STATE", "DEFLECTION", "FORCE", "SAMPLER_COMMAND",
        "SUPERVISOR_COMMAND", "VISION_COMMAND",
    }  # fmt: skip
    assert safety <= set(PROTECTED)
    # and the reports, so that a second rig on the group cannot enter this one's trial record
    assert {"WORKFLOW", "SAMPLER_STATUS", "COMPLETION", "TRAJECTORY"} <= set(PROTECTED)


# ---- keys -------------------------------------------------------------------------------------


def test_key_file_is_private_and_round_trips(tmp_path: Path) -> None:
    path = write_key_file(tmp_path / "rig.key")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    key = load_key_file(path)
    assert len(key) == auth.KEY_BYTES and key != load_key_file(write_key_file(tmp_path / "b.key"))
    with pytest.raises(AuthError, match="exists"):
        write_key_file(path)
    write_key_file(path, force=True)
    assert load_key_file(path) != key  # a rotation writes a new key


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644])
def test_a_key_others_may_read_is_refused_in_one_line(tmp_path: Path, mode: int) -> None:
    path = write_key_file(tmp_path / "rig.key")
    os.chmod(path, mode)
    with pytest.raises(
        AuthError, match=f"readable by group or others .mode {mode:04o}.: chmod 600"
    ):
        load_key_file(path)


def test_bad_key_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(AuthError, match="No such file"):
        load_key_file(tmp_path / "none.key")
    short = tmp_path / "short.key"
    short.write_text("abcd\n")
    short.chmod(0o600)
    with pytest.raises(AuthError, match="2 bytes, expected 32"):
        load_key_file(short)
    junk = tmp_path / "junk.key"
    junk.write_text("not hex\n")
    junk.chmod(0o600)
    with pytest.raises(AuthError, match="not a hex key"):
        load_key_file(junk)


def test_every_process_refuses_to_start_with_a_readable_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_key_file(tmp_path / "rig.key")
    os.chmod(path, 0o644)
    argv = ["sampler", "--source", "sim", "--duration", "1", "--lcm-url", "memq://"]
    rc = ards_run([*argv, "--key-file", str(path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "readable by group or others" in err[0], err


def test_a_network_bus_needs_a_key() -> None:
    with pytest.raises(AuthError, match=r"--key-file FILE .* or --insecure"):
        Bus("udpm://239.255.76.67:7667?ttl=0", "_nokey")


def test_keygen_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "k"
    assert ards_run(["keygen", str(path), "--json"]) == 0
    out = capsys.readouterr().out
    assert auth.key_id(load_key_file(path)) in out
    assert ards_run(["keygen", str(path)]) == 2  # an existing key is kept
    assert "exists" in capsys.readouterr().err


# ---- the envelope -----------------------------------------------------------------------------


def test_the_envelope_is_signed_t_as_lcm_gen_encodes_it() -> None:
    a = Authenticator.ephemeral(clock=FakeClock(12.5))
    payload = channels.channel(channels.FORCE).msg_class().encode()
    data = a.sign("FORCE_x", payload)
    env = auth.Signed.decode(data)
    assert env.utime == 12_500_000 and env.sender_id == a.sender_id and env.counter == 1
    assert env.len == len(payload) and bytes(env.payload) == payload
    assert len(env.tag) == 32 and env.encode() == data
    assert auth.payload_of(data) == payload and auth.payload_of(payload) == payload


# ---- every protected channel refuses what it must ----------------------------------------------


def _inject_all(bus: Bus, channel: str, clock: FakeClock) -> dict[str, bytes]:
    """One genuine message and one of each kind of bad one, as raw packets on the channel."""
    full = bus.full_name(channel)
    payload = channels.channel(channel).msg_class().encode()
    genuine = bus.auth.sign(full, payload)
    tampered = bytearray(bus.auth.sign(full, payload))
    tampered[auth.PAYLOAD_START + 8] ^= 0x40  # a byte of the message itself
    old = Authenticator(bus.auth.key, clock=FakeClock(clock.t - 10.0))  # an old log's message
    return {
        "genuine": genuine,
        "untagged": payload,
        "bad_tag (forged)": Authenticator.ephemeral(clock=clock).sign(full, payload),
        "bad_tag (tampered)": bytes(tampered),
        "replayed": genuine,
        "stale": old.sign(full, payload),
        "bad_tag (other channel)": bus.auth.sign(full + "_other", payload),
        "malformed": genuine[:-1],
    }


@pytest.mark.parametrize("channel", PROTECTED)
def test_forged_tampered_replayed_stale_untagged_are_refused_and_counted(channel: str) -> None:
    clock = FakeClock(1000.0)
    bus = Bus("memq://", "_a", clock=clock)
    got: list[object] = []
    bus.subscribe(channel, got.append)
    packets = _inject_all(bus, channel, clock)
    for data in packets.values():
        bus.lc.publish(bus.full_name(channel), data)
    bus.drain()
    assert len(got) == 1  # the genuine one only
    assert bus.stats.refused == Counter(
        {
            (channel, "untagged"): 1,
            (channel, "bad_tag"): 3,
            (channel, "replayed"): 1,
            (channel, "stale"): 1,
            (channel, "malformed"): 1,
        }
    )
    me = bus.auth.sender_id
    assert bus.stats.accepted_senders == Counter({(channel, me): 1})
    # per sender: the replay, the tampered, the other channel's and the cut one name this sender
    # (their claim; only the replay's tag was good), the plain one none, the forger and the old
    # log their own
    assert bus.stats.refused_senders[channel, auth.UNTAGGED_SENDER] == 1
    assert bus.stats.refused_senders[channel, me] == 4
    assert len(bus.stats.refused_senders) == 4
    assert f"{channel}: bad_tag 3" in bus.refusal_report()
    assert bus.stats.decode_errors[channel] == 0


def test_a_second_subscription_is_not_mistaken_for_a_replay() -> None:
    bus = Bus("memq://", "_two")
    a: list[object] = []
    b: list[object] = []
    bus.subscribe(channels.FORCE, a.append)
    bus.subscribe(channels.FORCE, b.append)
    for _ in range(3):
        bus.publish(channels.FORCE, channels.channel(channels.FORCE).msg_class())
    bus.drain()
    assert len(a) == len(b) == 3 and not bus.stats.refused


def test_reordered_messages_are_refused_and_a_restarted_sender_is_taken() -> None:
    clock = FakeClock(1000.0)
    bus = Bus("memq://", "", clock=clock)
    got: list[int] = []
    bus.subscribe(channels.FORCE, lambda m: got.append(m.seq))
    cls = channels.channel(channels.FORCE).msg_class
    sender = Authenticator(bus.auth.key, clock=clock)
    packets = []
    for seq in (1, 2, 3):
        m = cls()
        m.seq = seq
        packets.append(sender.sign("FORCE", m.encode()))
    for i in (0, 2, 1):  # the second overtaken by the third
        bus.lc.publish("FORCE", packets[i])
    restarted = Authenticator(bus.auth.key, clock=clock)  # a new boot identity, counter from 1
    m = cls()
    m.seq = 4
    bus.lc.publish("FORCE", restarted.sign("FORCE", m.encode()))
    bus.drain()
    assert got == [1, 3, 4]
    assert bus.stats.refused == Counter({("FORCE", "replayed"): 1})


def test_the_window_follows_the_bus_clock_on_memq() -> None:
    """The lockstep runtime's clock is simulated: its own messages are fresh on it however far
    simulated time is from the wall clock."""
    clock = FakeClock(5.0)
    bus = Bus("memq://", "", clock=clock)
    got: list[object] = []
    bus.subscribe(channels.FORCE, got.append)
    bus.publish(channels.FORCE, channels.channel(channels.FORCE).msg_class())
    clock.t += auth.WINDOW_S / 2
    bus.drain()
    bus.publish(channels.FORCE, channels.channel(channels.FORCE).msg_class())
    clock.t += auth.WINDOW_S * 2  # delivered later than the window allows
    bus.drain()
    assert len(got) == 1 and bus.stats.refused == Counter({("FORCE", "stale"): 1})


def test_insecure_sends_plain_and_says_so() -> None:
    bus = Bus("memq://", "", auth=Authenticator.insecure())
    raw: list[bytes] = []
    bus.lc.subscribe("FORCE", lambda _c, d: raw.append(d))
    got: list[object] = []
    bus.subscribe(channels.FORCE, got.append)
    bus.publish(channels.FORCE, channels.channel(channels.FORCE).msg_class())
    bus.drain()
    assert raw[0][:8] != auth.FINGERPRINT and len(got) == 1
    assert "INSECURE" in bus.auth_note()


def test_a_channel_marked_auth_0_travels_plain(monkeypatch: pytest.MonkeyPatch) -> None:
    """A future channel with auth = 0 in channels.csv (say, a debug preview) goes out plain."""
    reg = dict(channels.registry())
    reg["WORKFLOW"] = dataclasses.replace(reg["WORKFLOW"], authenticated=False)
    monkeypatch.setattr(channels, "registry", lambda: reg)
    bus = Bus("memq://", "")
    raw: list[bytes] = []
    bus.lc.subscribe("WORKFLOW", lambda _c, d: raw.append(d))
    got: list[object] = []
    bus.subscribe(channels.WORKFLOW, got.append)
    msg = channels.channel(channels.WORKFLOW).msg_class()
    bus.publish(channels.WORKFLOW, msg)
    bus.drain()
    assert raw == [msg.encode()] and len(got) == 1


# ---- never acted on ---------------------------------------------------------------------------


def _bad_copies(bus: Bus, channel: str, msg: object, earlier: bytes | None = None) -> list[bytes]:
    """A forged, a tampered, an untagged and (given an earlier genuine packet) a replayed copy."""
    full = bus.full_name(channel)
    payload = msg.encode()  # type: ignore[attr-defined]
    tampered = bytearray(bus.auth.sign(full, payload))
    tampered[-40] ^= 0x01
    out = [Authenticator.ephemeral(clock=bus.auth.clock).sign(full, payload), bytes(tampered)]
    out.append(payload)
    if earlier is not None:
        out.append(earlier)
    return out


def test_the_supervisor_does_not_resume_on_a_refused_acknowledge() -> None:
    rig = FakeRig(egg=FakeEgg(crack_at=100.0 + 20.0))
    captured: list[bytes] = []
    rig.bus.lc.subscribe("SUPERVISOR_COMMAND", lambda _c, d: captured.append(d))
    ack = SupervisorCommand()
    ack.command = SupervisorCommand.COMMAND_ACKNOWLEDGE
    ack.arg = "checked"
    rig.bus.publish(channels.SUPERVISOR_COMMAND, ack)  # before the crack: no effect, recorded
    rig.bus.drain()
    assert rig.run_trial(200) == "stopped_for_manual_check"
    rig.egg.crack_at = None
    for data in _bad_copies(rig.bus, channels.SUPERVISOR_COMMAND, ack, captured[0]):
        rig.bus.lc.publish("SUPERVISOR_COMMAND", data)
        rig.run(0.5)
        assert rig.sup.phase is Phase.EXCEPTION
    refused = {why: n for (ch, why), n in rig.bus.stats.refused.items()}
    assert sum(refused.values()) == 4 and refused["bad_tag"] == 2 and refused["untagged"] == 1
    rig.bus.publish(channels.SUPERVISOR_COMMAND, ack)  # the operator's own
    rig.run(1.0)
    assert rig.sup.phase is Phase.DRILLING


def test_refused_force_is_a_missing_force_to_the_watchdog() -> None:
    """While drilling the real FORCE stream stops and a forger's samples (0 N) take its place:
    the supervisor sees no FORCE and trips on its watchdog, as if the sensor were silent."""
    rig = FakeRig()
    rig.sup.start()
    rig.run(200, until=lambda: rig.sup.phase is Phase.DRILLING)
    assert rig.sup.phase is Phase.DRILLING
    rig.force_on = False
    forger = Authenticator.ephemeral(clock=rig.clock)
    cls = channels.channel(channels.FORCE).msg_class
    for _ in range(100):
        m = cls()
        m.utime = m.utime_sample = int(rig.clock() * 1e6)
        rig.bus.lc.publish("FORCE", forger.sign("FORCE", m.encode()))
        rig.run(1 / 128)
        if rig.sup.finished:
            break
    assert rig.sup.finished and "no FORCE sample" in rig.sup.trip_reason, rig.sup.trip_reason
    assert rig.bus.stats.refused["FORCE", "bad_tag"] >= 3


def test_the_sim_arm_does_not_move_on_a_refused_command() -> None:
    from sim_devices.devices.arm import MODE_MOVE_TO, make_command
    from sim_devices.world import World

    world = World("fresh", 1)
    bus = world.make_bus("memq://", "_arm")
    tip0 = world.arm.tip()
    earlier = bus.auth.sign(
        bus.full_name(channels.ARM_COMMAND),
        make_command(MODE_MOVE_TO, seq=1, target=(0.0, 0.0, 9.0), max_speed=2.0).encode(),
    )
    world.step(3.0)  # the earlier packet is now too old, and it was never delivered
    # Level: there is no FORCE here, and the arm's guard stops a descent without it.
    cmd = make_command(MODE_MOVE_TO, seq=7, target=(1.0, 1.0, tip0[2]), max_speed=2.0)
    for data in _bad_copies(bus, channels.ARM_COMMAND, cmd, earlier):
        bus.lc.publish(bus.full_name(channels.ARM_COMMAND), data)
    for _ in range(100):
        bus.drain()
        world.step(0.01)
    assert world.arm.tip() == pytest.approx(tip0) and world.arm.seq_ack != 7
    assert bus.stats.refused_total() == 4
    bus.publish(channels.ARM_COMMAND, cmd)
    for _ in range(100):
        bus.drain()
        world.step(0.01)
    assert world.arm.seq_ack == 7 and world.arm.tip()[0] > 0.5


def test_the_sampler_ignores_a_refused_stop_and_reports_it() -> None:
    from ards.sampler.config import SamplerConfig
    from ards.sampler.core import Sampler
    from ards.sampler.factory import SimOptions, build_source

    clock = FakeClock(0.0)
    bus = Bus("memq://", "", clock=clock)
    source, _ = build_source(SamplerConfig(source="sim"), clock, SimOptions())
    sampler = Sampler(source, bus, SamplerConfig(source="sim"), clock=clock)
    status: list[object] = []
    bus.subscribe(channels.SAMPLER_STATUS, status.append)
    sampler.start()
    stop = SamplerCommand()
    stop.command = SamplerCommand.COMMAND_STOP
    for data in _bad_copies(bus, channels.SAMPLER_COMMAND, stop):
        bus.lc.publish("SAMPLER_COMMAND", data)
    bus.drain()
    sampler.step_until(1.5, lambda t: setattr(clock, "t", t))
    bus.drain()
    assert sampler.counters.commands == 0 and sampler.counters.samples_total > 150
    assert "auth: 3 refused (SAMPLER_COMMAND: bad_tag 2, untagged 1)" in status[-1].message


# ---- logs -------------------------------------------------------------------------------------


def test_logs_unwrap_and_another_rigs_messages_are_left_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "two.lcmlog"
    ours, theirs = (
        Authenticator.ephemeral(clock=FakeClock(1000.0)),
        Authenticator.ephemeral(clock=FakeClock(1000.0)),
    )
    force = channels.channel(channels.FORCE).msg_class()
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for i, who in enumerate((ours, theirs, ours)):
        force.seq = i
        log.write_event(i, "FORCE", who.sign("FORCE", force.encode()))
    log.write_event(
        9, "WORKFLOW", ours.sign("WORKFLOW", channels.channel("WORKFLOW").msg_class().encode())
    )
    log.close()
    cls = channels.channel(channels.FORCE).msg_class
    unchecked = [cls.decode(d).seq for _, ch, d in read_log(path) if ch == "FORCE"]
    assert unchecked == [0, 1, 2]
    refused: Counter[str] = Counter()
    checked = [
        cls.decode(d).seq for _, ch, d in read_log(path, "", ours.key, refused) if ch == "FORCE"
    ]
    assert checked == [0, 2] and refused == Counter({"FORCE": 1})
    key_file = write_key_file(tmp_path / "ours.key", ours.key)
    out = tmp_path / "plain.lcmlog"
    assert ards_run(["unwrap", str(path), str(out), "--key-file", str(key_file)]) == 0
    assert "1 with a bad tag left out" in capsys.readouterr().out
    plain = [(ev.channel, ev.data) for ev in lcm.EventLog(str(out), "r")]
    assert [ch for ch, _ in plain] == ["FORCE", "FORCE", "WORKFLOW"]
    assert [cls.decode(d).seq for ch, d in plain if ch == "FORCE"] == [0, 2]  # plain messages


# ---- through real processes -------------------------------------------------------------------


@pytest.mark.hil
def test_the_sampler_process_refuses_forged_replayed_and_plain_commands(
    udpm_url: str, suffix: str, tmp_path: Path
) -> None:
    key_file = write_key_file(tmp_path / "rig.key")
    cmd = [sys.executable, "-m", "ards", "sampler", "--source", "sim", "--duration", "6"]
    cmd += ["--lcm-url", udpm_url, "--channel-suffix", suffix, "--key-file", str(key_file)]
    proc = subprocess.Popen([*cmd, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    bus = Bus(udpm_url, suffix, clock=time.monotonic, auth=Authenticator.from_key_file(key_file))
    force: list[object] = []
    status: list[object] = []
    bus.subscribe(channels.FORCE, force.append)
    bus.subscribe(channels.SAMPLER_STATUS, status.append)
    full = bus.full_name(channels.SAMPLER_COMMAND)
    captured: list[bytes] = []
    bus.lc.subscribe(full, lambda _c, d: captured.append(d))
    try:
        deadline = time.monotonic() + 20
        while len(force) < 50 and time.monotonic() < deadline:
            bus.handle(0.05)
        assert force, "no FORCE from the sampler process"
        tare = SamplerCommand()
        tare.command = SamplerCommand.COMMAND_TARE
        bus.publish(channels.SAMPLER_COMMAND, tare)  # genuine: answered "tared"
        while not captured:
            bus.handle(0.05)
        stop = SamplerCommand()
        stop.command = SamplerCommand.COMMAND_STOP
        for data in _bad_copies(bus, channels.SAMPLER_COMMAND, stop, captured[0]):
            bus.lc.publish(full, data)
        n = len(force)
        t_end = time.monotonic() + 2.5
        while time.monotonic() < t_end:
            bus.handle(0.05)
        assert len(force) - n > 200, "the sampler stopped on a refused STOP"
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    import json

    summary = json.loads(out)
    assert summary["auth"]["refused"] == {
        f"{channels.SAMPLER_COMMAND}/bad_tag": 2,
        f"{channels.SAMPLER_COMMAND}/replayed": 1,
        f"{channels.SAMPLER_COMMAND}/untagged": 1,
    }, err
    assert any("tared" in s.message for s in status)  # type: ignore[attr-defined]
    assert any("auth: 4 refused" in s.message for s in status), [s.message for s in status]  # type: ignore[attr-defined]


# ---- status and doctor ------------------------------------------------------------------------


def test_the_health_line_shows_refusals_and_insecure_mode() -> None:
    from ards.rig.health import HealthMonitor

    bus = Bus("memq://", "", clock=FakeClock(1000.0))
    health = HealthMonitor(bus, FakeClock(1000.0))
    assert health.line().endswith("auth on")
    bus.lc.publish("ARM_COMMAND", channels.channel(channels.ARM_COMMAND).msg_class().encode())
    bus.drain()
    assert "REFUSED ARM_COMMAND: untagged 1" in health.line()
    insecure = HealthMonitor(Bus("memq://", "", auth=Authenticator.insecure()), FakeClock(1000.0))
    assert "INSECURE" in insecure.line()


def test_doctor_checks_the_key_file(tmp_path: Path) -> None:
    from ards.cli.doctor import check_key_file

    path = write_key_file(tmp_path / "rig.key")
    good = check_key_file(str(path))
    assert good.ok and auth.key_id(load_key_file(path)) in good.detail
    os.chmod(path, 0o640)
    bad = check_key_file(str(path))
    assert not bad.ok and "readable by group or others" in bad.detail


@pytest.mark.hil
def test_doctor_listening_names_the_senders_and_what_was_refused(
    udpm_url: str, suffix: str, tmp_path: Path
) -> None:
    import argparse
    import threading

    from ards.cli.doctor import check_bus_authentication

    key_file = write_key_file(tmp_path / "rig.key")
    rig = Bus(udpm_url, suffix, auth=Authenticator.from_key_file(key_file))
    stranger = Bus(udpm_url, suffix, auth=Authenticator.ephemeral())  # another rig's key
    done = threading.Event()

    def publish() -> None:
        msg = channels.channel(channels.FORCE).msg_class()
        while not done.is_set():
            rig.publish(channels.FORCE, msg)
            stranger.publish(channels.FORCE, msg)
            time.sleep(0.01)

    thread = threading.Thread(target=publish)
    thread.start()
    try:
        args = argparse.Namespace(
            lcm_url=udpm_url, channel_suffix=suffix, key_file=str(key_file), insecure=False
        )
        args.listen = 1.0
        check = check_bus_authentication(args)
    finally:
        done.set()
        thread.join()
    assert not check.ok
    assert "accepted from 1 sender(s)" in check.detail and "FORCE: bad_tag" in check.detail
    assert f"FORCE/{stranger.auth.sender_id:016x}" in check.detail


def test_insecure_is_on_every_status_line_of_the_sampler(
    caplog: pytest.LogCaptureFixture,
) -> None:
    argv = ["sampler", "--source", "sim", "--duration", "0.3", "--lcm-url", "memq://"]
    with caplog.at_level(logging.INFO, logger="ards.cli.sampler"):
        assert ards_run([*argv, "--insecure"]) == 0
    lines = [r.getMessage() for r in caplog.records if r.name == "ards.cli.sampler"]
    assert len(lines) >= 2 and all("INSECURE" in ln for ln in lines), lines


def test_the_vision_service_takes_no_baseline_on_a_refused_command() -> None:
    from test_vision_service import make

    t, bus, src, det, svc, _ = make()
    cmd = channels.message_class("vision_command_t")()
    cmd.command = cmd.COMMAND_CAPTURE_BASELINE
    for data in _bad_copies(bus, channels.VISION_COMMAND, cmd):
        bus.lc.publish("VISION_COMMAND", data)
    bus.drain()
    src.seqs = [1, 2]
    for now in (0.0, 0.05):
        t.t = now
        svc.step()
    assert det.baseline is None and not svc.has_baseline
    assert bus.stats.refused_total() == 3


def test_a_forged_arm_fault_or_deflection_changes_nothing() -> None:
    rig = FakeRig()
    rig.sup.start()
    rig.run(200, until=lambda: rig.sup.phase is Phase.DRILLING)
    state = channels.channel(channels.ARM_STATE).msg_class()
    state.fault = 3
    state.fault_message = "forged"
    defl = channels.channel(channels.DEFLECTION).msg_class()
    defl.state, defl.d_mean_mm = defl.STATE_DETACHABLE, 0.5  # a "crack"
    for _ in range(20):
        for ch, msg in ((channels.ARM_STATE, state), (channels.DEFLECTION, defl)):
            for data in _bad_copies(rig.bus, ch, msg):
                rig.bus.lc.publish(ch, data)
        rig.run(0.05)
    assert rig.sup.phase is Phase.DRILLING and not rig.sup.trip_reason
    assert rig.bus.stats.refused_total() == 20 * 2 * 3


def test_a_real_rigs_processes_all_get_the_rig_key(tmp_path: Path) -> None:
    import argparse

    from ards.cli.up import rig_specs

    key = write_key_file(tmp_path / "rig.key")
    toml = tmp_path / "rig.toml"
    toml.write_text(f'key_file = "{key}"\n[sampler]\ncommand = ["my-sampler"]\n')
    args = argparse.Namespace(
        key_file=None, insecure=False, no_operator=False, operator_port=None, operator_bind=None
    )
    args.workflow_config = None
    args.record_frames = False
    specs, _url, _suffix, key_file = rig_specs(str(toml), tmp_path, args)
    assert key_file == str(key)
    ards_children = [s for s in specs if "ards" in s.argv]
    assert {s.name for s in ards_children} == {"operator", "vision", "supervisor"}
    for spec in ards_children:
        i = spec.argv.index("--key-file")
        assert spec.argv[i + 1] == str(key) and "--insecure" not in spec.argv


def test_up_refuses_a_readable_rig_key_before_starting_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = write_key_file(tmp_path / "rig.key")
    key.chmod(0o644)
    toml = tmp_path / "rig.toml"
    toml.write_text(f'key_file = "{key}"\n')
    assert ards_run(["up", "--config", str(toml), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "chmod 600" in err[0], err
    assert not (tmp_path / "run" / "supervisor.log").exists()
