"""``ards sampler``: options and config file, one-line errors, --json, clean SIGTERM."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def sampler(*args: str, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ards", "sampler", "--lcm-url", "memq://", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--source", "sim", "--rate", "100"], "rate = 100.0"),
        (["--source", "sim", "--sim-faults", "zap@1"], "fault kind 'zap'"),
        (["--source", "sim", "--sim-faults", "nack"], "KIND@SECONDS"),
        (["--source", "sim", "--duration", "-1"], "--duration"),
        (["--source", "ads1115", "--i2c-bus", "97"], "cannot open /dev/i2c-97"),
        (["--source", "can", "--can-interface", "nonexistent"], "cannot open CAN"),
        (["--config", "/nonexistent/sampler.toml"], "does not exist"),
    ],
)
def test_bad_input_is_one_line(args: list[str], expect: str) -> None:
    out = sampler(*args)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and expect in lines[0], out.stderr


def test_address_out_of_range_is_shown_in_hex(capsys: pytest.CaptureFixture[str]) -> None:
    from ards.cli import run

    assert run(["sampler", "--lcm-url", "memq://", "--address", "0x50"]) == 2
    assert capsys.readouterr().err.strip() == (
        "ards sampler: option address = 0x50: must be <= 0x4b"
    )
    assert run(["sampler", "--lcm-url", "memq://", "--address", "64"]) == 2
    assert "address = 0x40: must be >= 0x48" in capsys.readouterr().err


def test_address_that_is_no_number_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    from ards.cli import run

    with pytest.raises(SystemExit) as exc:
        run(["sampler", "--address", "foo"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --address: invalid i2c address value: 'foo'" in err
    assert "<lambda>" not in err


def test_bad_config_key_names_the_field(tmp_path: Path) -> None:
    cfg = tmp_path / "sampler.toml"
    cfg.write_text('source = "sim"\nsensitivty = 0.4\n')
    out = sampler("--config", str(cfg))
    assert out.returncode == 2 and "sensitivty = 0.4: unknown setting" in out.stderr


def test_config_file_with_overrides_and_json_summary(tmp_path: Path) -> None:
    cfg = tmp_path / "sampler.toml"
    cfg.write_text('source = "sim"\nrate = 250\nsensitivity = 0.25\noffset = 0.1\n')
    out = sampler("--config", str(cfg), "--rate", "475", "--duration", "1.0", "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["source"] == "sim" and summary["rate_nominal_hz"] == 475
    assert summary["samples_total"] > 300
    assert summary["emulator"]["duplicate_reads"] == 0
    assert "sampler:" in out.stderr  # progress goes to stderr


def test_sigterm_stops_cleanly() -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ards",
            "sampler",
            "--source",
            "sim",
            "--lcm-url",
            "memq://",
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Its first line comes after the signal handlers are set (a loaded host can take longer
    # than a fixed sleep to import and get there); then let it sample a while.
    first = proc.stderr.readline() if proc.stderr is not None else ""
    assert "sampler: source sim" in first, first  # a log line: time, level, logger name
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, first + err
    summary = json.loads(out)
    assert summary["samples_total"] > 0 and summary["state"] == 4  # STATE_STOPPED
