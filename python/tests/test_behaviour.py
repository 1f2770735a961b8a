"""What Python users expect: errors of the right class with the command
line's message, Ctrl-C within a second, the GIL released, the notebook."""

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import ROOT, SMALL

import slidemap


@pytest.mark.parametrize(
    "kwargs, flags, cls",
    [
        (dict(window=-1.0), ["--window", "-1"], slidemap.SettingError),
        (dict(x="fs=0:3"), ["--x", "fs=0:3"], slidemap.SettingError),
        (dict(set={"zz": 1.5}), ["--set", "zz=1.5"], slidemap.SettingError),
        (dict(set={"fs": 1.5}), ["--set", "fs=1.5"], slidemap.SettingError),
        (
            dict(set={"f0": -1.5}, x="fs=0:3:4"),
            ["--set", "f0=-1.5", "--x", "fs=0:3:4"],
            slidemap.SettingError,
        ),
        (
            dict(x="fs=0:3:100000", y="f0=2:5:100000"),
            ["--x", "fs=0:3:100000", "--y", "f0=2:5:100000"],
            slidemap.SettingError,
        ),
        (dict(steps_per_period=2), ["--steps-per-period", "2"], slidemap.SettingError),
        (dict(x="omega=0:3:4"), ["--x", "omega=0:3:4"], slidemap.SettingError),
    ],
)
def test_bad_input_raises_the_cli_message(cli, tmp_path, kwargs, flags, cls):
    with pytest.raises(cls) as raised:
        slidemap.sweep(
            backend="cpu", **{**(SMALL if "window" not in kwargs else {"progress": False}), **kwargs}
        )
    assert isinstance(raised.value, ValueError) and isinstance(raised.value, slidemap.Error)
    short = [] if "--window" in flags else ["--transient", 6, "--window", 3]
    done = cli("sweep", "--backend", "cpu", *short, *flags, "--out", tmp_path / "never", check=False)
    assert done.returncode != 0
    line = done.stderr.strip().splitlines()[-1].removeprefix("error: ")
    # The same line, with each flag spelt as its keyword.
    line = re.sub(r"--set '(\w+)=([^']*)'", r"set['\1']=\2", line)
    line = re.sub(r"--set (\w+)=", r"set['\1']=", line)
    for flag, keyword in [
        ("--window", "window"),
        ("--x", "x"),
        ("--y", "y"),
        ("--steps-per-period", "steps_per_period"),
    ]:
        line = line.replace(flag, keyword)
    assert str(raised.value) == line
    assert not (tmp_path / "never").exists()


def test_bad_types_and_names_raise_setting_errors():
    with pytest.raises(slidemap.SettingError, match=r"^transient 'long' must be a number$"):
        slidemap.sweep(transient="long")
    with pytest.raises(slidemap.SettingError, match=r"^backend 'cuda' is not one of"):
        slidemap.sweep(backend="cuda", **SMALL)
    with pytest.raises(slidemap.SettingError, match=r"^x0 \(1, 2\) must be three numbers"):
        slidemap.sweep(x0=(1, 2))
    with pytest.raises(slidemap.SettingError, match=r"^set \['fs'\] must be a dict"):
        slidemap.sweep(set=["fs"])


def test_a_folder_without_a_map_raises_a_data_error(tmp_path):
    with pytest.raises(slidemap.DataError, match="map.parquet cannot be read: no such file"):
        slidemap.open_map(tmp_path)
    assert isinstance(slidemap.DataError("x"), OSError)


# Python's own SIGINT handler, as an interactive session has it (a process
# started in the background of a shell inherits SIGINT ignored).
CTRL_C = """
import os, signal, threading, time, slidemap
signal.signal(signal.SIGINT, signal.default_int_handler)
def interrupt():
    time.sleep(1.5)
    global sent
    sent = time.monotonic()
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=interrupt).start()
try:
    slidemap.sweep("fs=0:3:512", "f0=2:5:512", backend="cpu", progress=False)
    print("finished")
except KeyboardInterrupt:
    print("interrupted", time.monotonic() - sent)
"""


def test_ctrl_c_stops_a_512_squared_sweep_within_a_second():
    done = subprocess.run([sys.executable, "-c", CTRL_C], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    word, *rest = done.stdout.split()
    assert word == "interrupted", done.stdout
    assert float(rest[0]) < 1.0, f"KeyboardInterrupt came {rest[0]} s after SIGINT"


FOLDER_CTRL_C = """
import os, signal, sys, threading, time, slidemap
signal.signal(signal.SIGINT, signal.default_int_handler)
def interrupt():
    time.sleep(1.5)
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=interrupt).start()
try:
    slidemap.bifurcation("fs=0:3:200000", backend="cpu", out=sys.argv[1], progress=False)
    print("finished")
except KeyboardInterrupt:
    print("interrupted")
"""


def test_ctrl_c_leaves_no_half_written_folder(tmp_path):
    out = tmp_path / "bifurcation"
    done = subprocess.run(
        [sys.executable, "-c", FOLDER_CTRL_C, str(out)], capture_output=True, text=True, timeout=300
    )
    assert done.stdout.split() == ["interrupted"], done.stdout + done.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_progress_is_quiet_without_tqdm():
    code = (
        "import sys; sys.modules['tqdm'] = None; import slidemap; "
        "slidemap.sweep('fs=1:2:2', 'f0=2:3:2', backend='cpu', transient=6.0, window=3.0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout == "" and done.stderr == "", done.stderr


def test_a_sweep_releases_the_gil():
    ticks = []
    running = threading.Event()

    def tick():
        while not running.is_set():
            time.sleep(0.001)
        while running.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.005)

    other = threading.Thread(target=tick)
    other.start()
    running.set()
    started = time.monotonic()
    slidemap.sweep("fs=0:3:128", "f0=2:5:128", backend="cpu", transient=100.0, window=50.0, progress=False)
    seconds = time.monotonic() - started
    running.clear()
    other.join()
    during = [t for t in ticks if started < t < started + seconds]
    # A thread that sleeps 5 ms a tick ticks about 200 times a second when
    # the sweep lets it run; with the GIL held it would not tick at all.
    assert seconds > 0.3, f"the sweep took only {seconds:.2f} s"
    assert len(during) > 0.5 * seconds / 0.006, f"{len(during)} ticks in {seconds:.2f} s"


def test_the_notebook_runs():
    import nbformat
    from nbclient import NotebookClient

    path = ROOT / "examples" / "notebook.ipynb"
    book = nbformat.read(path, as_version=4)
    os.environ["SLIDEMAP_NOTEBOOK_SMALL"] = "1"
    try:
        NotebookClient(
            book, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
        ).execute()
    finally:
        del os.environ["SLIDEMAP_NOTEBOOK_SMALL"]
    outputs = [o for cell in book.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 2


def test_every_public_name_has_a_docstring_and_the_stubs_cover_the_native_module():
    for name in slidemap.__all__:
        if name != "__version__":
            assert (getattr(slidemap, name).__doc__ or "").strip(), name
    for name in dir(slidemap.Map):
        if not name.startswith("_"):
            assert (getattr(slidemap.Map, name).__doc__ or "").strip(), f"Map.{name}"
    stubs = (Path(slidemap.__file__).parent / "_slidemap.pyi").read_text()
    native = [n for n in dir(slidemap._slidemap) if not n.startswith("_")]
    assert native and all(f"def {n}(" in stubs or f"class {n}:" in stubs for n in native), native


def test_a_sweep_prints_nothing_behind_the_callers_back(tmp_path):
    """Without XDG_RUNTIME_DIR (a notebook's kernel often has none),
    Mesa's Vulkan loader printed an error line for every GPU probe; the
    library now gives the process a temporary one first."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"}
    script = (
        "import slidemap; slidemap.sweep('fs=0:3:4', 'f0=2:5:4', transient=6.3, window=3.2, progress=False)"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == "" and done.stdout == "", (done.stdout, done.stderr)


def test_a_traces_removed_direction_is_the_float_minus_infinity():
    """A sticking cell's spectrum has a direction the sliding entry
    removed: run.json writes it as the text "-inf", which the summary
    must give back as a float."""
    t = slidemap.trace(set={"fs": 1.5, "f0": 3.0}, transient=20.0, window=10.0, lyapunov=True, progress=False)
    assert t.summary["lyap3"] == float("-inf")
    assert isinstance(t.summary["lyap1"], float) and t.summary["lyap1"] < 0.0
    assert t.summary["regime"] == "stick_slip"


def test_a_trace_shows_no_empty_bar_and_bars_need_no_widgets(capfd):
    """A trace is one reference run: its bar only ever read "0.00it". And
    without ipywidgets the text bar is used, where tqdm.auto warned
    "IProgress not found" in a notebook."""
    pytest.importorskip("tqdm")
    import importlib.util

    from slidemap import _progress

    slidemap.trace(set={"fs": 1.5}, transient=6.3, window=3.2, progress=True)
    err = capfd.readouterr().err
    assert "it/s" not in err and "0.00it" not in err, err
    if importlib.util.find_spec("ipywidgets") is None:
        import tqdm

        assert _progress._tqdm() is tqdm.tqdm
