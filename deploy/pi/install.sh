#!/usr/bin/env bash
# Install the ARDS force sampler on a Raspberry Pi (64-bit Raspberry Pi OS), as root:
#
#   sudo deploy/pi/install.sh            # packages, I2C, /opt/ards/venv, config, key, systemd unit
#   sudo deploy/pi/install.sh --key rig.key   # install the rig's key (made on the host PC)
#   deploy/pi/install.sh --venv-only --prefix DIR   # only the Python install (no root needed)
#
# Works on a running Pi and in a chroot preparing an SD-card image (no systemd running there:
# the unit is enabled offline). ARDS_PI_ROOT=DIR stands in for / (tests only).
# The Pi profile: `pip install .[pi] -Ccmake.define.ARDS_WITH_HOST_CPP=OFF`, i.e. the sampler,
# the LCM types and the firmware library, without the C++ vision core, OpenCV or onnxruntime.
# Safe to run again (an upgrade: the venv is updated, an existing config is kept).
set -euo pipefail

REPO="$(cd "$(dirname "$0")/../.." && pwd)"
PREFIX=/opt/ards
VENV_ONLY=0
EXTRAS="pi"
KEY_SRC=""
ROOT="${ARDS_PI_ROOT:-}"
while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) PREFIX="$2"; shift 2 ;;
    --venv-only) VENV_ONLY=1; shift ;;
    --no-gpiod) EXTRAS=""; shift ;;
    --key) KEY_SRC="$2"; shift 2 ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "install.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
log() { echo "[ards-pi] $*"; }

if [ "$VENV_ONLY" -eq 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then echo "install.sh: run as root (sudo), or use --venv-only" >&2; exit 2; fi
  log "system packages"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    python3 python3-venv python3-dev build-essential cmake ninja-build i2c-tools can-utils \
    libglib2.0-0  # the lcm wheel's liblcm links GLib (a minimal root has none)
  log "enabling I2C"
  if command -v raspi-config >/dev/null; then
    raspi-config nonint do_i2c 0
  else
    for cfg in "$ROOT/boot/firmware/config.txt" "$ROOT/boot/config.txt"; do
      if [ -f "$cfg" ]; then
        grep -q '^dtparam=i2c_arm=on' "$cfg" || echo 'dtparam=i2c_arm=on' >>"$cfg"
        break
      fi
    done
    grep -qx 'i2c-dev' "$ROOT/etc/modules" 2>/dev/null || echo 'i2c-dev' >>"$ROOT/etc/modules"
  fi
  getent group i2c >/dev/null || groupadd --system i2c
  getent group gpio >/dev/null || groupadd --system gpio
  id ards >/dev/null 2>&1 || useradd --system --no-create-home --shell /usr/sbin/nologin ards
  usermod -a -G i2c,gpio ards
fi

log "Python environment in $PREFIX/venv (Pi profile: no host_cpp, no OpenCV, no onnxruntime)"
mkdir -p "$PREFIX"
[ -x "$PREFIX/venv/bin/python" ] || python3 -m venv "$PREFIX/venv"
"$PREFIX/venv/bin/python" -m pip install -q --upgrade pip
spec="$REPO"
[ -n "$EXTRAS" ] && spec="$REPO[$EXTRAS]"
"$PREFIX/venv/bin/python" -m pip install -q "$spec" \
  -Ccmake.define.ARDS_WITH_HOST_CPP=OFF -Cbuild-dir="$PREFIX/build"
"$PREFIX/venv/bin/ards-sampler" --help >/dev/null

if [ "$VENV_ONLY" -eq 0 ]; then
  ETC="$ROOT/etc/ards"
  mkdir -p "$ETC"
  if [ ! -f "$ETC/sampler.toml" ]; then
    install -m 0644 "$REPO/deploy/pi/sampler.toml" "$ETC/sampler.toml"
    log "wrote /etc/ards/sampler.toml (edit the calibration: sensitivity, offset)"
  else
    log "kept the existing /etc/ards/sampler.toml"
  fi
  # The rig's key: one per rig, the same file on the host PC (docs/threat_model.md). Readable by
  # the service user only: the sampler refuses a key that group or others may read.
  KEY="$ETC/rig.key"
  if [ -n "$KEY_SRC" ]; then
    install -m 0600 "$KEY_SRC" "$KEY"
    log "installed the rig key from $KEY_SRC"
  elif [ ! -f "$KEY" ]; then
    "$PREFIX/venv/bin/ards" keygen "$KEY" >/dev/null
    log "made a new rig key /etc/ards/rig.key: copy it to the host PC (mode 0600), e.g."
    log "  scp /etc/ards/rig.key host:/etc/ards/rig.key   (or --key FILE with the host's key)"
  else
    log "kept the existing rig key /etc/ards/rig.key"
  fi
  chown ards:ards "$KEY"
  chmod 0600 "$KEY"
  install -m 0644 "$REPO/deploy/pi/README.md" "$PREFIX/README-pi.md"
  UNITS="$ROOT/etc/systemd/system"
  mkdir -p "$UNITS"
  install -m 0644 "$REPO/deploy/pi/ards-sampler.service" "$UNITS/ards-sampler.service"
  if [ -d "$ROOT/run/systemd/system" ]; then  # systemd is running (not a chroot)
    systemctl daemon-reload
    systemctl enable ards-sampler.service
  else
    # An SD-card image prepared in a chroot: no systemd to reload; enabling is only the
    # symlink, which systemctl makes offline (or we do, with an older systemctl).
    log "systemd is not running here (a chroot?): enabling the unit offline"
    if ! systemctl enable ards-sampler.service 2>/dev/null; then
      mkdir -p "$UNITS/multi-user.target.wants"
      ln -sf /etc/systemd/system/ards-sampler.service \
        "$UNITS/multi-user.target.wants/ards-sampler.service"
    fi
  fi
  log "enabled ards-sampler.service; start it with: systemctl start ards-sampler"
  log "(a reboot is needed once if I2C was just enabled)"
fi
log "done"
