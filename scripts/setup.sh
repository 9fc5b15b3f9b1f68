#!/usr/bin/env bash
# Set up everything ycbv needs on a fresh Debian machine, once: Debian packages, .venv, pip packages.
# Re-running is cheap: each step is skipped where it is already done.
set -euo pipefail
cd "$(dirname "$0")/.."

# libusb: open3d; EGL/GL/OSMesa: headless rendering; chromium: the browser test of the annotation tool
APT_PACKAGES=(libusb-1.0-0 libegl1 libgl1 libosmesa6 chromium)

missing=()
for p in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "[setup] installing Debian packages: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    echo "[setup] creating .venv"
    "$PY" -m venv .venv
fi

stamp=.venv/.ycbv-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "[setup] installing pip packages into .venv (the CPU torch wheel first)"
    .venv/bin/python -m pip install -q --upgrade pip
    # torch first, pinned: the local CPU wheel; a bare range would pull a multi-GB CUDA build.
    .venv/bin/python -m pip install -q torch==2.13.0
    # full: every command's dependencies; a user of the format, metrics and BOP alone needs only `pip install .`
    .venv/bin/python -m pip install -q -e ".[full,test,ray]"
    .venv/bin/python -m pip check
    echo "$want" > "$stamp"
fi
