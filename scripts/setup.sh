#!/usr/bin/env bash
# Idempotent set-up: Debian packages, the .venv at the repository root from requirements.lock,
# and a colcon build of ros2_ws (only when its sources changed).  Safe to run any number of times.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
log() { printf '[setup] %s\n' "$*" >&2; }

# 1. System packages (odrive==0.5.4 needs libusb-1.0 at build and run time).
APT_PACKAGES=(libusb-1.0-0 libusb-1.0-0-dev)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# 2. The virtual environment, re-installed only when requirements.lock changes.
LOCK_SHA=$(sha256sum requirements.lock | cut -d' ' -f1)
STAMP=.venv/.doggo-lock-sha256
if [ ! -x .venv/bin/python ] || [ "$(cat "$STAMP" 2>/dev/null)" != "$LOCK_SHA" ]; then
  log "creating .venv from requirements.lock (about 1-2 minutes)"
  [ -x .venv/bin/python ] || python3 -m venv .venv
  .venv/bin/python -m pip install -q --upgrade "pip==26.3" || .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.lock
  # docs/build.md: make sure setuptools stayed below 80 after torch.
  .venv/bin/python - <<'PY'
import setuptools, sys
major = int(setuptools.__version__.split(".")[0])
sys.exit(f"setuptools {setuptools.__version__} >= 80 breaks colcon --symlink-install" if major >= 80 else 0)
PY
  echo "$LOCK_SHA" > "$STAMP"
else
  log ".venv up to date"
fi

# 3. colcon build when the workspace sources changed.
SRC_SHA=$( { find ros2_ws/src -type f ! -path '*/__pycache__/*' ! -name '*.pyc' -print0 | sort -z | xargs -0 sha256sum; echo "$LOCK_SHA"; } | sha256sum | cut -d' ' -f1)
BSTAMP=ros2_ws/install/.doggo-src-sha256
if [ ! -f ros2_ws/install/setup.bash ] || [ "$(cat "$BSTAMP" 2>/dev/null)" != "$SRC_SHA" ]; then
  log "colcon build (sources changed)"
  mkdir -p ros2_ws/log
  # --symlink-install leaves a link in build/ for every source file; one whose file was since
  # deleted (a removed config) dangles, and setuptools then fails on it: drop those first.
  [ -d ros2_ws/build ] && find ros2_ws/build -xtype l -delete
  if ! (
    # shellcheck disable=SC1091
    . .venv/bin/activate
    export AMENT_PREFIX_PATH="$VIRTUAL_ENV"
    cd ros2_ws
    colcon --log-base log build --symlink-install --event-handlers console_cohesion+ summary+
  ) > ros2_ws/log/colcon-build.out 2>&1; then
    cat ros2_ws/log/colcon-build.out >&2
    log "colcon build failed"
    exit 1
  fi
  echo "$SRC_SHA" > "$BSTAMP"
else
  log "colcon install space up to date"
fi
