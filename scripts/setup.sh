#!/usr/bin/env bash
# Installs what slidemap and its tests need beyond the Rust toolchain, on
# Debian or Ubuntu: the Vulkan loader and Mesa's Vulkan drivers (they
# include lavapipe, a software GPU with f64 and timestamp queries, for
# machines without a GPU); with --tests also a Python environment in .venv
# (about 700 MB) in which the tests build and test the Python package and
# run the book's data recipes, and Chromium with its WebDriver
# (chromedriver), in which the tests drive `slidemap explore`'s page. Each
# part is skipped when it is already there.
set -euo pipefail
cd "$(dirname "$0")/.."
tests=0
for arg in "$@"; do
    case "$arg" in
    --tests) tests=1 ;;
    *)
        echo "setup: unknown option '$arg' (the only one is --tests)" >&2
        exit 2
        ;;
    esac
done
sudo=""
if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
fi
# Installs Debian packages, quietly.
apt_install() {
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "$@" >/dev/null
}
have_vulkan() {
    ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1' &&
        ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1
}
if ! have_vulkan; then
    if command -v apt-get >/dev/null 2>&1; then
        apt_install mesa-vulkan-drivers libvulkan1
        have_vulkan && echo "setup: Vulkan driver installed"
    else
        echo "setup: no apt-get here; install a Vulkan driver by hand (the CPU backend works without one)" >&2
    fi
fi
# The tests' Python: the data recipes' readers, and what the Python
# package is built (maturin), run (numpy, pandas, xarray, tqdm; dask for
# the lazy maps) and tested
# (pytest, nbclient and a kernel for the notebook, matplotlib) and linted
# (ruff) with.
PYTHON_PACKAGES="pandas pyarrow polars duckdb maturin numpy xarray dask tqdm pytest matplotlib nbclient nbformat ipykernel ruff"
python_ok() {
    .venv/bin/python -c "import pandas, pyarrow, polars, duckdb, maturin, numpy, xarray, dask, tqdm, pytest, matplotlib, nbclient, nbformat, ipykernel, ruff" >/dev/null 2>&1
}
if [ "$tests" = 1 ] && ! python_ok; then
    if command -v python3 >/dev/null 2>&1 && python3 -m venv .venv 2>/dev/null; then
        # shellcheck disable=SC2086
        .venv/bin/python -m pip install -q --disable-pip-version-check $PYTHON_PACKAGES &&
            echo "setup: .venv with $PYTHON_PACKAGES"
    else
        echo "setup: no python3 with venv here; the Python tests will say they skipped" >&2
    fi
fi
# The explore page's tests: a headless Chromium driven through WebDriver.
if [ "$tests" = 1 ] && ! { command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; }; then
    if command -v apt-get >/dev/null 2>&1; then
        apt_install chromium chromium-driver &&
            echo "setup: chromium and chromedriver installed"
    else
        echo "setup: no apt-get here; install Chromium and chromedriver by hand, or the explore page's browser test will say it skipped" >&2
    fi
fi
