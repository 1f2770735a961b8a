"""The book's Python page runs as written."""

import re
import subprocess
import sys

from conftest import ROOT, SHORT_CLI


def test_the_python_page_runs_as_written(cli, tmp_path):
    cli(
        "sweep",
        "--x",
        "fs=1:2:6",
        "--y",
        "f0=2:3:5",
        *SHORT_CLI,
        "--out",
        tmp_path / "out" / "sweep",
    )
    page = (ROOT / "docs" / "guide" / "python.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```$", page, flags=re.S | re.M)
    assert len(blocks) >= 4
    for block in blocks:
        done = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, capture_output=True, text=True)
        assert done.returncode == 0, f"this recipe failed:\n{block}\n{done.stderr}"
    # The error the page shows is the one raised.
    shown = re.search(r"print\(e\)\s+# (.*)", page).group(1)
    done = subprocess.run([sys.executable, "-c", blocks[-1]], capture_output=True, text=True)
    assert done.stdout.strip() == shown
