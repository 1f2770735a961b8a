#!/usr/bin/env bash
# Installs what slidemap and its tests need beyond the Rust toolchain, on
# Debian or Ubuntu: the Vulkan loader and Mesa's Vulkan drivers (they
# include lavapipe, a software GPU with f64 and timestamp queries, for
# machines without a GPU), and a Python environment in .venv with pandas,
# pyarrow, polars and DuckDB, in which the tests run the book's data
# recipes. Each part is skipped when it is already there.
set -euo pipefail
cd "$(dirname "$0")/.."
have_vulkan() {
    ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1' &&
        ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1
}
if ! have_vulkan; then
    if command -v apt-get >/dev/null 2>&1; then
        sudo=""
        if [ "$(id -u)" -ne 0 ]; then
            sudo="sudo"
        fi
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends mesa-vulkan-drivers libvulkan1 >/dev/null
        have_vulkan && echo "setup: Vulkan driver installed"
    else
        echo "setup: no apt-get here; install a Vulkan driver by hand (the CPU backend works without one)" >&2
    fi
fi
python_ok() {
    .venv/bin/python -c "import pandas, pyarrow, polars, duckdb" >/dev/null 2>&1
}
if ! python_ok; then
    if command -v python3 >/dev/null 2>&1 && python3 -m venv .venv 2>/dev/null; then
        .venv/bin/python -m pip install -q --disable-pip-version-check pandas pyarrow polars duckdb &&
            echo "setup: .venv with pandas, pyarrow, polars and duckdb"
    else
        echo "setup: no python3 with venv here; the data recipes' test will say it skipped" >&2
    fi
fi
