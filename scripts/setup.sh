#!/usr/bin/env bash
# One-time (and idempotent) set-up for `make demo` and `make test` on Debian 12 as root:
# system packages, the loopback multicast route, the virtual environment in .venv.
# Safe to run again: it installs only what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

log() { echo "[setup] $*"; }
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else "$@"; fi; }

# --- system packages -------------------------------------------------------------------------
APT_PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  python3 python3-venv python3-dev
  libopencv-dev libeigen3-dev libgtest-dev libgmock-dev
  libglib2.0-0 iproute2
  clang libclang-rt-14-dev
)
if [ "${ARDS_PROFILE:-host}" = "pi" ]; then
  APT_PACKAGES=(build-essential cmake ninja-build python3 python3-venv python3-dev libglib2.0-0 iproute2 i2c-tools)
fi
# Opt-in parts: ARDS_SETUP_EXTRAS="browser java ros firmware" (space- or comma-separated).
extras=${ARDS_SETUP_EXTRAS:-}
for extra in ${extras//,/ }; do
  case "$extra" in
    browser) APT_PACKAGES+=(chromium) ;;           # the operator page's test (make test-browser)
    java) APT_PACKAGES+=(default-jdk-headless) ;;  # ards_msgs.jar for lcm-spy (ards spy)
    # ROS 1 for `ards arm-bridge`'s SmartArmStack backend and its simulated robot (make test-ros)
    ros) APT_PACKAGES+=(python3-rospy python3-rosmaster python3-sensor-msgs python3-std-msgs) ;;
    # the sensor-node image's ARM toolchain and QEMU (make firmware, make test-firmware); ~50 s
    firmware) APT_PACKAGES+=(gcc-arm-none-eabi qemu-system-arm) ;;
    *) log "unknown word in ARDS_SETUP_EXTRAS: $extra (known: browser java ros firmware)"; exit 1 ;;
  esac
done
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null; then
    log "installing system packages: ${missing[*]}"
    as_root apt-get update -qq
    DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq --no-install-recommends "${missing[@]}"
  else
    log "missing system packages (${missing[*]}) and no apt-get here: install them by hand"
    exit 1
  fi
fi

# --- loopback multicast for LCM (udpm) ---------------------------------------------------------
if ! ip route get 239.255.76.67 2>/dev/null | grep -q " dev lo"; then
  log "routing 239.255.0.0/16 over loopback for LCM"
  as_root ip link set lo multicast on || true
  as_root ip route replace 239.255.0.0/16 dev lo || log "could not add the multicast route (not root?); udpm tests will fail"
fi

# --- Python environment --------------------------------------------------------------------------
PY=${ARDS_PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)'; then
  log "$PY is older than 3.11; set ARDS_PYTHON to a newer interpreter"
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  log "creating .venv with $("$PY" --version)"
  "$PY" -m venv .venv
fi
# Build requirements are installed into the venv so the (editable) build needs no isolation.
BUILD_REQS=(scikit-build-core pybind11 "lcm==1.5.3")
stamp=.venv/.ards-build-reqs
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  log "installing build requirements"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q "${BUILD_REQS[@]}"
  touch "$stamp"
fi
log "ok"
