#!/usr/bin/env bash
# The test command (README, .ci/run): installs what the tests need (lavapipe, Mesa's CPU
# Vulkan driver, for the GPU tests; Xvfb, a virtual X display, for the window tests), then runs
# the whole workspace's tests.
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || need+=(mesa-vulkan-drivers)
command -v Xvfb >/dev/null 2>&1 || need+=(xvfb)
# What xvfb-run and the window tests' X11 client (winit, which loads these at run time) need.
for pkg in xauth libxkbcommon-x11-0 libx11-xcb1 libxcursor1 libxi6 libxrandr2; do
    dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
    echo "installing ${need[*]}..."
    export DEBIAN_FRONTEND=noninteractive
    $( [ "$(id -u)" = 0 ] || echo sudo ) apt-get update -qq
    $( [ "$(id -u)" = 0 ] || echo sudo ) apt-get install -y -qq "${need[@]}" >/dev/null
fi

# The GPU tests run on whatever Vulkan adapter exists; on CI that is lavapipe.
export RAYPACK_SHARED="${RAYPACK_SHARED:-$(cd .. && pwd)/shared}"
# Test binaries open Vulkan themselves: without XDG_RUNTIME_DIR, Mesa's device-select layer
# makes libwayland print an "error:" line per process (the CLI switches it off on its own).
[ -n "${XDG_RUNTIME_DIR:-}" ] || export NODEVICE_SELECT="${NODEVICE_SELECT:-1}"
cargo test --workspace --locked --no-fail-fast "$@"
