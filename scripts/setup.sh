#!/usr/bin/env bash
# Installs what slidemap needs beyond the Rust toolchain on Debian or Ubuntu:
# the Vulkan loader and Mesa's Vulkan drivers, which include lavapipe, a
# software GPU with f64 and timestamp queries, for machines without a GPU.
set -euo pipefail
have_vulkan() {
    ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1' &&
        ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1
}
if have_vulkan; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup: no apt-get here; install a Vulkan driver by hand (the CPU backend works without one)" >&2
    exit 0
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
fi
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends mesa-vulkan-drivers libvulkan1 >/dev/null
have_vulkan && echo "setup: Vulkan driver installed"
