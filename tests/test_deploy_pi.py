"""deploy/pi, as far as a machine without a Pi allows: the unit file verified, the example
config loads, the install script is valid, and (slow) the Pi profile really installs into a
fresh venv without the host-only parts."""

from __future__ import annotations

import configparser
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from ards.config import load_toml
from ards.sampler.config import SamplerConfig

PI = Path(__file__).resolve().parent.parent / "deploy" / "pi"
UNIT = PI / "ards-sampler.service"


def unit_sections() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read_string(UNIT.read_text())
    return parser


def test_unit_keys() -> None:
    unit = unit_sections()
    svc = unit["Service"]
    assert svc["ExecStart"] == "/opt/ards/venv/bin/ards-sampler --config /etc/ards/sampler.toml"
    assert svc["Restart"] == "on-failure" and float(svc["RestartSec"]) > 0
    assert svc["KillSignal"] == "SIGTERM"
    assert "ARDS_LCM_URL=udpm://239.255.76.67:7667?ttl=1" in svc["Environment"]
    assert '"ARDS_KEY_FILE=/etc/ards/rig.key"' in svc["Environment"]
    assert "time-sync.target" in unit["Unit"]["After"]  # the freshness window needs the clock
    assert unit["Unit"]["StartLimitIntervalSec"] == "0"
    assert unit["Install"]["WantedBy"] == "multi-user.target"
    assert svc["CPUSchedulingPolicy"] == "fifo"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze here")
def test_unit_verifies(tmp_path: Path) -> None:
    # The venv does not exist here: point ExecStart at a binary that does, keep all else.
    text = UNIT.read_text().replace("/opt/ards/venv/bin/ards-sampler", shutil.which("true") or "")
    copy = tmp_path / "ards-sampler.service"
    copy.write_text(text)
    out = subprocess.run(
        ["systemd-analyze", "verify", str(copy)], capture_output=True, text=True, timeout=60
    )
    problems = [
        line
        for line in (out.stdout + out.stderr).splitlines()
        if str(copy) in line or "Unknown" in line or "Failed" in line
    ]
    assert out.returncode == 0 and not problems, out.stdout + out.stderr


def test_example_config_loads_and_documents_every_key() -> None:
    cfg = load_toml(SamplerConfig, PI / "sampler.toml")
    assert cfg.source == "ads1115" and cfg.rate == 128 and cfg.address == 0x48
    assert cfg.ready == "rdy" and cfg.i2c_bus == 1
    text = (PI / "sampler.toml").read_text()
    for field in SamplerConfig.__dataclass_fields__:
        assert f"\n{field} =" in text, f"{field} is not in the example config"


def test_install_script_parses() -> None:
    out = subprocess.run(["bash", "-n", str(PI / "install.sh")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    help_out = subprocess.run(
        ["bash", str(PI / "install.sh"), "--bogus"], capture_output=True, text=True
    )
    assert help_out.returncode == 2 and "unknown option --bogus" in help_out.stderr


STUBS = {
    # Commands the root part runs, each logging its arguments; `id -u` says root.
    "apt-get": "",
    "raspi-config": None,  # absent: the script edits config.txt and /etc/modules itself
    "getent": "exit 0",
    "groupadd": "",
    "useradd": "",
    "usermod": "",
    "id": '[ "$1" = "-u" ] && echo 0; exit 0',
    "chown": "",
    "systemctl": '[ -n "$SYSTEMCTL_FAILS" ] && exit 1; exit 0',
}


def _fake_install(tmp_path: Path, *, systemd_running: bool, systemctl_fails: bool = False):
    """install.sh as root on a stand-in root directory, with the system commands stubbed and
    the venv already built (its python a stub: the Pi-profile build is the slow test below)."""
    root, stubs, prefix = tmp_path / "root", tmp_path / "bin", tmp_path / "opt"
    calls = tmp_path / "calls.log"
    for d in (root / "boot" / "firmware", root / "etc", stubs, prefix / "venv" / "bin"):
        d.mkdir(parents=True)
    (root / "boot" / "firmware" / "config.txt").write_text("# pi\n")
    if systemd_running:
        (root / "run" / "systemd" / "system").mkdir(parents=True)
    for name, body in STUBS.items():
        if body is None:
            continue
        stub = stubs / name
        stub.write_text(f'#!/bin/sh\necho "{name} $*" >>"{calls}"\n{body}\n')
        stub.chmod(0o755)
    venv = prefix / "venv" / "bin"
    for name in ("python", "ards-sampler"):
        (venv / name).write_text("#!/bin/sh\nexit 0\n")
        (venv / name).chmod(0o755)
    (venv / "ards").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m ards "$@"\n')
    (venv / "ards").chmod(0o755)
    env = {
        "PATH": f"{stubs}:/usr/bin:/bin",
        "ARDS_PI_ROOT": str(root),
        "HOME": str(tmp_path),
    } | ({"SYSTEMCTL_FAILS": "1"} if systemctl_fails else {})
    out = subprocess.run(
        ["bash", str(PI / "install.sh"), "--prefix", str(prefix)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return root, calls.read_text().splitlines(), out.stdout


def test_install_on_a_running_pi_reloads_and_enables_and_makes_a_private_key(
    tmp_path: Path,
) -> None:
    root, calls, out = _fake_install(tmp_path, systemd_running=True)
    apt = next(c for c in calls if c.startswith("apt-get") and "install" in c)
    assert "libglib2.0-0" in apt.split()  # the lcm wheel's liblcm needs GLib
    assert "systemctl daemon-reload" in calls and "systemctl enable ards-sampler.service" in calls
    key = root / "etc" / "ards" / "rig.key"
    from ards.auth import load_key_file

    assert stat.S_IMODE(key.stat().st_mode) == 0o600 and len(load_key_file(key)) == 32
    assert f"chown ards:ards {key}" in calls
    assert "copy it to the host PC" in out
    assert (root / "etc" / "systemd" / "system" / "ards-sampler.service").is_file()
    assert "dtparam=i2c_arm=on" in (root / "boot" / "firmware" / "config.txt").read_text()


@pytest.mark.parametrize("systemctl_fails", [False, True])
def test_install_in_a_chroot_enables_offline_without_daemon_reload(
    tmp_path: Path, systemctl_fails: bool
) -> None:
    root, calls, out = _fake_install(
        tmp_path, systemd_running=False, systemctl_fails=systemctl_fails
    )
    assert not any("daemon-reload" in c for c in calls), calls
    assert "enabling the unit offline" in out
    wants = root / "etc/systemd/system/multi-user.target.wants/ards-sampler.service"
    if systemctl_fails:  # an older systemctl that cannot enable offline: the symlink by hand
        assert os.readlink(wants) == "/etc/systemd/system/ards-sampler.service"
    else:
        assert "systemctl enable ards-sampler.service" in calls and not wants.exists()


def test_install_keeps_a_key_and_installs_a_given_one(tmp_path: Path) -> None:
    from ards.auth import load_key_file, write_key_file

    given = write_key_file(tmp_path / "host.key")
    root = tmp_path / "root"
    _fake_install(tmp_path, systemd_running=True)
    key = root / "etc" / "ards" / "rig.key"
    first = load_key_file(key)
    out = subprocess.run(
        ["bash", str(PI / "install.sh"), "--prefix", str(tmp_path / "opt"), "--key", str(given)],
        capture_output=True,
        text=True,
        env={"PATH": f"{tmp_path / 'bin'}:/usr/bin:/bin", "ARDS_PI_ROOT": str(root)},
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert load_key_file(key) == load_key_file(given) != first
    assert stat.S_IMODE(key.stat().st_mode) == 0o600


def test_readme_gives_the_pi_install_command_of_deploy_pi() -> None:
    def pi_installs(path: Path) -> set[str]:
        lines = path.read_text().splitlines()
        return {ln.strip() for ln in lines if "pip install" in ln and "HOST_CPP=OFF" in ln}

    expected = pi_installs(PI / "README.md")
    assert expected == {"pip install '.[pi]' -Ccmake.define.ARDS_WITH_HOST_CPP=OFF"}
    assert pi_installs(PI.parent.parent / "README.md") == expected


@pytest.mark.slow
def test_pi_profile_installs_into_a_fresh_venv(tmp_path: Path) -> None:
    prefix = tmp_path / "ards"
    out = subprocess.run(
        ["bash", str(PI / "install.sh"), "--venv-only", "--prefix", str(prefix)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    py = prefix / "venv" / "bin" / "python"
    probe = (
        "import importlib.util as u, json\n"
        "import ards.sampler, ards_msgs, ards_fw, ards.proto, gpiod\n"
        "from ards import channels\n"
        "print(json.dumps({m: u.find_spec(m) is not None for m in "
        "('cv2', 'onnxruntime', 'ards._host', 'scipy', 'matplotlib')} | "
        "{'force': channels.channel(channels.FORCE).type_name, "
        "'fw': ards_fw.library_path().exists()}))\n"
    )
    res = subprocess.run([str(py), "-c", probe], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    import json

    found = json.loads(res.stdout)
    assert found == {
        "cv2": False,
        "onnxruntime": False,
        "ards._host": False,
        "scipy": False,
        "matplotlib": False,
        "force": "force_sample_t",
        "fw": True,
    }
    run = subprocess.run(
        [
            *(str(prefix / "venv" / "bin" / "ards-sampler"), "--source", "sim"),
            *("--duration", "1", "--lcm-url", "memq://", "--json"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    assert '"samples_total"' in run.stdout
    assert sys.executable != str(py)
