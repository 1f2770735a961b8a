"""Shared fixtures: the command line to compare against, and small runs."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: A small, short map every test can afford on two cores.
SMALL = dict(transient=6.0, window=3.0, progress=False)
#: The same settings on the command line, on the CPU backend.
SHORT_CLI = ("--backend", "cpu", "--transient", 6, "--window", 3)


def cli_path() -> str:
    found = os.environ.get("SLIDEMAP_BIN") or shutil.which("slidemap")
    if not found:
        built = ROOT / "target" / "release" / "slidemap"
        if not built.exists():
            pytest.skip("no slidemap binary: set SLIDEMAP_BIN or run cargo build --release")
        found = str(built)
    return found


@pytest.fixture(scope="session")
def cli():
    """Runs the slidemap command line; gives back the finished process."""
    binary = cli_path()

    def run(*args, check=True):
        done = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
        if check and done.returncode != 0:
            raise AssertionError(f"slidemap {' '.join(map(str, args))} failed:\n{done.stderr}")
        return done

    return run
