#!/usr/bin/env bash
# The prepared GPU check for a session lent a device machine (an NVIDIA
# H100 with no Rust and no network): wgpu parity against the reference and
# the throughput table, in one run. It expects a release binary built on
# the session's machine in dist/slidemap and the Vulkan loader's .deb files
# in .gl/ (both carried; see the README, "Checking on a GPU").
set -uo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-out/device}"
mkdir -p "$out"
for f in .gl/*.deb; do dpkg -x "$f" /; done
ldconfig
if ! ls /usr/share/vulkan/icd.d/*nvidia* /etc/vulkan/icd.d/*nvidia* >/dev/null 2>&1; then
    export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
export XDG_RUNTIME_DIR="$(mktemp -d)"
bin=dist/slidemap
nvidia-smi -L 2>&1 | tee "$out/gpu.txt"
# 1. Parity: every backend, the GPU's included, against the reference.
$bin validate --x fs=0:3:40 --y f0=2:5:40 --out "$out/validate" 2>&1 | tee "$out/validate.txt"
# 2. Throughput on the default map and on a 1024 x 1024 map, GPU only for the big one.
$bin bench --out "$out/bench-default" 2>&1 | tee "$out/bench-default.txt"
$bin bench --gpu-only --no-simt --x fs=0:3:1024 --y f0=2:5:1024 --out "$out/bench-1024" 2>&1 | tee "$out/bench-1024.txt"
# 3. The Lyapunov spectrum's cost on the GPU: the default map without and with it.
$bin bench --gpu-only --no-simt --lyapunov --out "$out/bench-lyapunov" 2>&1 | tee "$out/bench-lyapunov.txt"
# 4. The default map end to end on the GPU.
/usr/bin/time -v $bin sweep --backend gpu --out "$out/sweep" 2>&1 | tail -25 | tee "$out/sweep.txt"
