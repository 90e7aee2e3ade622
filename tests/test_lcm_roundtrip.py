"""Cross-language LCM: a C++ program built against the generated headers publishes every type;
Python decodes each field for field, over memq:// and over udpm:// on loopback; the wheel's
lcm-logger records a run that lcm.EventLog reads back and lcm-logplayer replays."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import lcm
import pytest
from ards import channels
from ards.lcm_bus import lcm_tool

# What tests/cpp/lcm_publish_all.cpp puts in each message.
EXPECTED: dict[str, dict[str, object]] = {
    "FORCE": dict(
        utime=1000001,
        utime_sample=1000000,
        seq=42,
        raw=-12345,
        volts=-0.771563,
        force_n=0.375,
        status=4,
    ),
    "SAMPLER_STATUS": dict(
        utime=2000000,
        source="ads1115",
        rate_nominal_hz=128.0,
        rate_measured_hz=131.25,
        samples_total=1280,
        drops_total=2,
        errors_total=3,
        tare_n=0.0125,
        state=2,
        message="2 NACKs in the last second",
    ),
    "SAMPLER_COMMAND": dict(utime=3000000, command=4, arg=250.0),
    "ARM_COMMAND": dict(
        utime=4000000,
        seq=7,
        mode=2,
        target_mm=[1.5, -2.25, 0.125],
        velocity_mm_s=[0.0, 0.0, -0.05],
        max_speed_mm_s=2.0,
        spindle_on=True,
    ),
    "ARM_STATE": dict(
        utime=5000000,
        seq_ack=7,
        tip_mm=[4.0, 0.0, -0.3],
        tip_velocity_mm_s=[0.5, -0.5, 0.0],
        mode=1,
        moving=True,
        spindle_on=False,
        fault=1,
        fault_message="target z below workspace",
    ),
    "DEFLECTION": dict(
        utime=6000000,
        utime_frame=5990000,
        frame_seq=1234,
        state=1,
        inner_mean_mm=-0.18,
        outer_mean_mm=-0.01,
        d_mean_mm=-0.17,
        threshold_mm=0.12,
        inner_px=20000,
        outer_px=30000,
        valid_fraction=0.93,
        processing_ms=6.5,
    ),
    "COMPLETION": dict(
        utime=7000000,
        cycle=12,
        num_points=32,
        level=[i / 32 for i in range(32)],
        average=sum(i / 32 for i in range(32)) / 32,
    ),
    "TRAJECTORY": dict(
        utime=8000000,
        cycle=12,
        num_points=4,
        x_mm=[4.0, 0.0, -4.0, 0.0],
        y_mm=[0.0, 4.0, 0.0, -4.0],
        z_mm=[-0.1, -0.2, -0.3, -0.4],
    ),
    "WORKFLOW": dict(
        utime=9000000,
        phase=3,
        cycle=30,
        average_completion=0.83,
        palpation_round=2,
        repeat_round=1,
        num_palpation_points=4,
        palpation_result=[1, 2, 0, 0],
        force_n=0.21,
        d_mean_mm=0.05,
        message="palpating point 3 of 4",
    ),
    "VISION_COMMAND": dict(utime=10000000, command=1, arg="baseline"),
    "SUPERVISOR_COMMAND": dict(utime=11000000, command=5, arg="checked by operator"),
}


def check_fields(channel: str, msg: object) -> None:
    for name, want in EXPECTED[channel].items():
        got = getattr(msg, name)
        if isinstance(want, list):
            assert list(got) == pytest.approx(want), f"{channel}.{name}"
        elif isinstance(want, float):
            assert got == pytest.approx(want), f"{channel}.{name}"
        else:
            assert got == want, f"{channel}.{name}"


def test_expectations_cover_every_registered_channel() -> None:
    assert set(EXPECTED) == set(channels.registry())


def publisher(build_dir: Path) -> Path:
    exe = build_dir / "tests" / "cpp" / "ards_lcm_publish_all"
    assert exe.exists(), f"{exe} not built"
    return exe


def test_cpp_to_python_over_memq(build_dir: Path, suffix: str) -> None:
    out = subprocess.run(
        [publisher(build_dir), "memq://", suffix, "1", "0", "--dump"],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    ).stdout
    seen = {}
    for line in out.splitlines():
        full, hexdata = line.split(" ")
        name = full.removesuffix(suffix)
        seen[name] = channels.channel(name).msg_class.decode(bytes.fromhex(hexdata))
    assert set(seen) == set(EXPECTED)
    for name, msg in seen.items():
        check_fields(name, msg)


@pytest.mark.hil
def test_cpp_to_python_over_udpm(build_dir: Path, suffix: str, udpm_url: str) -> None:
    lc = lcm.LCM(udpm_url)
    seen: dict[str, object] = {}

    def on_msg(full: str, data: bytes) -> None:
        name = full.removesuffix(suffix)
        seen[name] = channels.channel(name).msg_class.decode(data)

    lc.subscribe(f".*{suffix}", on_msg)
    proc = subprocess.Popen([publisher(build_dir), udpm_url, suffix, "20", "50"])
    deadline = time.monotonic() + 10
    while len(seen) < len(EXPECTED) and time.monotonic() < deadline:
        lc.handle_timeout(100)
    proc.wait(timeout=10)
    assert proc.returncode == 0
    assert set(seen) == set(EXPECTED)
    for name, msg in seen.items():
        check_fields(name, msg)


@pytest.mark.hil
def test_lcm_logger_records_and_logplayer_replays(
    build_dir: Path, suffix: str, udpm_url: str, tmp_path: Path
) -> None:
    log_path = tmp_path / "run.lcmlog"
    logger = subprocess.Popen(
        [
            lcm_tool("lcm-logger"),
            f"--lcm-url={udpm_url}",
            f"--channel=.*{suffix}",
            "-f",
            str(log_path),
        ],
    )
    try:
        time.sleep(0.5)  # the logger must be subscribed before the run starts
        subprocess.run([publisher(build_dir), udpm_url, suffix, "3", "50"], check=True, timeout=30)
        time.sleep(0.5)
    finally:
        logger.terminate()
        logger.wait(timeout=10)

    logged: dict[str, object] = {}
    for event in lcm.EventLog(str(log_path), "r"):
        name = event.channel.removesuffix(suffix)
        logged[name] = channels.channel(name).msg_class.decode(event.data)
    assert set(logged) == set(EXPECTED)
    for name, msg in logged.items():
        check_fields(name, msg)

    # Replay on a separate suffix-free provider URL port so only the player's packets arrive.
    replay_url = "udpm://239.255.76.68:7668?ttl=0"
    lc = lcm.LCM(replay_url)
    replayed: set[str] = set()
    lc.subscribe(f".*{suffix}", lambda full, data: replayed.add(full.removesuffix(suffix)))
    player = subprocess.Popen(
        [lcm_tool("lcm-logplayer"), f"--lcm-url={replay_url}", "-s", "4", str(log_path)]
    )
    deadline = time.monotonic() + 15
    while replayed != set(EXPECTED) and time.monotonic() < deadline:
        lc.handle_timeout(100)
    player.wait(timeout=15)
    assert replayed == set(EXPECTED)
