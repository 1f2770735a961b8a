"""What Python users expect: errors of the right class with the command
line's message, Ctrl-C within a second, the GIL released, the notebook."""

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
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


#: The command line's flags that no Python keyword stands for, and why.
CLI_ONLY = {
    "help": "clap's",
    "json": "a function returns its report",
    "out": "named `out` where a folder is kept; the in-memory map has none",
    "figure_width": "figures are drawn by the command line",
    "figure_format": "figures are drawn by the command line",
    "figure_ratio": "figures are drawn by the command line",
    "adapter": "the GPU is chosen by backend= from Python",
    "tile": "the in-memory map runs whole",
    "shard": "the in-memory map runs whole",
    "shards": "the in-memory map runs whole",
    "overwrite": "the in-memory map writes no folder",
    "format": "the in-memory map writes no table",
    "x": "boundary over a map is param= and y= from Python",
    "points": "a Python axis always has its count",
    "no_paper_points": "paper_points= (True by default) from Python",
}

#: Flags a command takes with the shared ensemble flags, and refuses (it
#: computes no spectrum).
UNUSED = {("boundary", "lyapunov"), ("validate", "lyapunov")}


def test_every_command_line_setting_has_its_keyword_with_the_same_default(cli):
    """Every flag of sweep, trace, bifurcation, boundary and validate is a
    keyword of the function of that name, with the default `--help`
    gives, unless CLI_ONLY says why not."""
    import inspect
    import re
    import subprocess

    from conftest import cli_path

    for command in ("sweep", "trace", "bifurcation", "boundary", "validate"):
        text = subprocess.run([cli_path(), command, "--help"], capture_output=True, text=True).stdout
        flags, current = {}, None
        for line in text.splitlines():
            m = re.match(r"\s+(?:-\w, )?--([a-z0-9-]+)", line)
            if m:
                current = m.group(1).replace("-", "_")
                flags[current] = None
            d = re.search(r"\[default: ([^\]]+)\]", line)
            if d and current:
                flags[current] = d.group(1)
        keywords = inspect.signature(getattr(slidemap, command)).parameters
        for flag, default in flags.items():
            if flag in CLI_ONLY or (command, flag) in UNUSED:
                continue
            assert flag in keywords, f"slidemap.{command} has no keyword {flag} (--{flag.replace('_', '-')})"
            if default is None:
                continue
            given = keywords[flag].default
            try:
                same = float(default) == float(given)
            except (TypeError, ValueError):
                same = str(default) == str(given)
            assert same, f"slidemap.{command}({flag}={given!r}), where --{flag} defaults to {default}"


def test_the_keywords_defaults_come_from_the_librarys_table():
    """The keywords' defaults are the library's one table of them, the
    table the command line's flags read too."""
    import inspect

    table = slidemap._slidemap.defaults()
    assert {"transient", "window", "rtol", "backend", "param", "points"} <= set(table)
    seen = 0
    for command in ("sweep", "trace", "bifurcation", "boundary", "validate", "explore"):
        for name, keyword in inspect.signature(getattr(slidemap, command)).parameters.items():
            if name in table and not (command == "boundary" and name == "param"):
                assert keyword.default == table[name], f"slidemap.{command}({name}=...)"
                seen += 1
    assert seen >= 30


def test_the_new_keywords_do_what_their_flags_do(cli, tmp_path):
    """backlash=, event_cap= and the basin keywords give the command
    line's map; a model file refuses backlash= as the command line
    refuses --backlash."""
    short = dict(transient=6.283185307179586, window=3.141592653589793, backend="cpu", progress=False)
    dead = slidemap.sweep("fs=0:3:5", "f0=2:5:4", backlash="deadzone", event_cap=4, **short)
    out = tmp_path / "dead"
    horizon = ("--transient", short["transient"], "--window", short["window"])
    cli("sweep", "--x", "fs=0:3:5", "--y", "f0=2:5:4", "--backlash", "deadzone", "--event-cap", 4,
        *horizon, "--backend", "cpu", "--out", out)  # fmt: skip
    opened = slidemap.open_map(out).to_xarray()
    for name in ("duty", "period", "x1_max"):
        assert np.array_equal(dead.to_xarray()[name].values, opened[name].values), name
    basin = slidemap.sweep("x1_0=-2:2:4", "x3_0=8:12:3", set={"fs": 2.55, "f0": 2.0}, attractors=2, **short)
    labels = set(basin.to_pandas()["attractor"].astype(str))
    # At most two labels; later attractors are "other".
    assert labels <= {"0", "1", "other", "diverged"}, labels
    with pytest.raises(slidemap.SettingError, match="backlash"):
        slidemap.sweep(
            "F=0:1:2", "omega=0.5:1:2", model=slidemap.Model("coulomb_oscillator"), backlash="deadzone"
        )
