"""What Python hands the package: numpy's numbers taken as the numbers they
are, out-of-range numbers and strings for booleans refused as
``SettingError`` naming the keyword and its range, Ctrl-C heard within a
second inside the reference integrator, and a server on every network
warned of as the command line warns."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import SMALL

import slidemap

#: Every numeric kind a notebook hands over for a real number.
REALS = [
    np.float32,
    np.float64,
    np.int64,
    np.int32,
    lambda v: np.array(v),
    lambda v: np.array(v, dtype=np.float32),
]
#: And for a whole number.
WHOLES = [np.int64, np.int32, np.uint16, lambda v: np.array(v), int]


def small_sweep(**kwargs):
    base = dict(x="fs=0.5:2.5:3", y="f0=2:4:2", backend="cpu", **SMALL)
    base.update(kwargs)
    return slidemap.sweep(**base)


@pytest.fixture(scope="module")
def plain():
    """The sweep every numpy spelling below must equal, cell for cell."""
    return small_sweep(x=("fs", 0.0, 2.0, 3), steps_per_period=32, set={"f1": 2.0}, x0=(0.0, 0.0, 0.0))


@pytest.mark.parametrize("real", REALS)
@pytest.mark.parametrize("whole", WHOLES[:3])
def test_numpy_numbers_are_taken_for_every_numeric_argument(plain, real, whole):
    # Values every kind holds exactly (an integer kind holds no 0.5).
    m = small_sweep(
        x=("fs", real(0), real(2), whole(3)),
        transient=real(6),
        window=real(3),
        steps_per_period=whole(32),
        set={"f1": real(2)},
        x0=np.zeros(3, dtype=np.float32),
    )
    np.testing.assert_array_equal(m["duty"], plain["duty"])
    assert m["fs"].tolist() == plain["fs"].tolist()


def test_numpy_numbers_reach_every_study(tmp_path):
    t = slidemap.trace(
        set={"fs": np.float32(2.5)},
        transient=np.int64(6),
        window=np.float64(3.0),
        t_end=np.float32(10.0),
        dt_out=np.array(0.5),
        lyapunov=np.bool_(False),
        progress=False,
    )
    same = slidemap.trace(set={"fs": 2.5}, transient=6.0, window=3.0, t_end=10.0, dt_out=0.5, progress=False)
    assert t.samples.equals(same.samples) and len(t.samples) > 10
    table = slidemap.bifurcation(
        ("fs", np.float32(0), np.float64(3), np.int64(3)), ics=np.int64(1), backend="cpu", **SMALL
    )
    assert len(table["fs"].unique()) == 3
    report = slidemap.validate(
        ("fs", 1.0, 2.0, np.int32(2)),
        ("f0", 2.0, 3.0, np.int32(2)),
        paper_points=np.bool_(False),
        cpu_only=np.bool_(True),
        **SMALL,
    )
    assert len(report["comparisons"]) > 0


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(transient=10**400), r"^transient an integer of 401 digits is beyond the largest float"),
        (dict(window=-(10**400)), r"^window an integer of 401 digits is beyond the largest float"),
        (
            dict(steps_per_period=2**70),
            r"^steps_per_period 1\.181e\+21 must be an integer from 0 to 4294967295$",
        ),
        (
            dict(steps_per_period=np.uint64(2**63)),
            r"^steps_per_period 9\.223e\+18 must be an integer from 0 to",
        ),
        (dict(x=("fs", 0, 3, 2**70)), r"^x count 1\.181e\+21 must be an integer from 1 to"),
        (dict(x=("fs", 0, 3, 0)), r"^x count 0 must be an integer from 1 to"),
        (dict(set={"fs": 10**400}), r"^set\['fs'\] an integer of 401 digits is beyond the largest float"),
        (dict(x0=(0, 0, 10**400)), r"^x0\[2\] an integer of 401 digits"),
        (dict(transient=np.float64("nan")), r"transient"),
        (dict(steps_per_period=np.float64(32.0)), r"^steps_per_period 32\.0 must be an integer$"),
        (dict(transient=np.array([6.0, 7.0])), r"^transient array\(\[6\., 7\.\]\) must be a number$"),
        (dict(transient=np.bool_(True)), r"^transient True must be a number, not a boolean$"),
        (dict(lyapunov="no"), r"^lyapunov 'no' must be True or False$"),
        (dict(lyapunov=1), r"^lyapunov 1 must be True or False$"),
        (dict(progress="no"), r"^progress 'no' must be True, False, None or a callable"),
    ],
)
def test_numbers_out_of_range_and_strings_for_booleans_are_setting_errors(kwargs, needle):
    base = dict(x="fs=0:3:2", y="f0=2:5:2", backend="cpu", transient=6.0, window=3.0, progress=False)
    base.update(kwargs)
    with pytest.raises(slidemap.SettingError, match=needle):
        slidemap.sweep(**base)


def test_every_study_refuses_strings_for_booleans_and_negative_counts():
    with pytest.raises(slidemap.SettingError, match=r"^lyapunov 'false' must be True or False$"):
        slidemap.trace(lyapunov="false", progress=False)
    with pytest.raises(slidemap.SettingError, match=r"^paper_points 'no' must be True or False$"):
        slidemap.validate(paper_points="no", progress=False)
    with pytest.raises(slidemap.SettingError, match=r"^cpu_only 'yes' must be True or False$"):
        slidemap.validate(cpu_only="yes", progress=False)
    with pytest.raises(slidemap.SettingError, match=r"^ics -1 must be an integer from 1 to 4294967295$"):
        slidemap.bifurcation(ics=-1, progress=False)
    with pytest.raises(slidemap.SettingError, match=r"^port 70000 must be an integer from 0 to 65535$"):
        slidemap.explore(port=np.int64(70000), progress=False)
    with pytest.raises(slidemap.SettingError, match=r"^tol 'small' must be a number$"):
        slidemap.boundary(tol="small", progress=False)


# Python's own SIGINT handler, as an interactive session has it; the
# signal is sent 1.5 s into a run of the reference integrator.
INTERRUPTED = """
import os, signal, sys, tempfile, threading, time, slidemap
signal.signal(signal.SIGINT, signal.default_int_handler)
sent = None
def interrupt():
    global sent
    time.sleep(1.5)
    sent = time.monotonic()
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=interrupt).start()
before = set(os.listdir(tempfile.gettempdir()))
try:
    STUDY
    print("finished")
except KeyboardInterrupt:
    left = [n for n in set(os.listdir(tempfile.gettempdir())) - before if n.startswith("slidemap-")]
    print("interrupted", time.monotonic() - sent, len(left))
"""


@pytest.mark.parametrize(
    "study",
    [
        "slidemap.trace(t_end=1e6, lyapunov=True, progress=False)",
        "slidemap.trace(t_end=2e4, dt_out=1e-4, progress=False)",
        # Long enough (about 6 s on two cores) that the interrupt at 1.5 s
        # always lands inside it: the 12 x 12 grid took 1.6 s, and a faster
        # machine finished it first.
        "slidemap.validate('fs=0:3:24', 'f0=2:5:24', cpu_only=True, progress=False)",
    ],
)
def test_ctrl_c_stops_the_reference_within_a_second_and_leaves_no_folder(study, tmp_path):
    code = INTERRUPTED.replace("STUDY", study)
    env = dict(**__import__("os").environ, TMPDIR=str(tmp_path))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    word, *rest = done.stdout.split()
    assert word == "interrupted", done.stdout
    assert float(rest[0]) < 1.0, f"KeyboardInterrupt came {rest[0]} s after SIGINT"
    assert rest[1] == "0", "a temporary folder was left behind"


def test_a_server_on_every_network_is_warned_of(cli, tmp_path):
    out = tmp_path / "map"
    cli(
        "sweep",
        "--x",
        "fs=0:3:3",
        "--y",
        "f0=2:5:3",
        "--backend",
        "cpu",
        "--transient",
        6,
        "--window",
        3,
        "--out",
        out,
    )
    with pytest.warns(UserWarning, match=r"listening on 0\.0\.0\.0: any machine that can reach it"):
        page = slidemap.explore(out, host="0.0.0.0", port=0, progress=False)
    page.stop()
    with pytest.raises(slidemap.SettingError, match=r"^host 'here' is not an IP address$"):
        slidemap.explore(out, host="here", progress=False)
