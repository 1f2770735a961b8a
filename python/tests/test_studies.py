"""Traces, bifurcation diagrams, boundaries and validations from Python
equal the command line's files."""

import json

import pandas as pd
from conftest import SHORT_CLI
from pandas.testing import assert_frame_equal

import slidemap


def test_trace_equals_the_cli_trace(cli, tmp_path):
    out = tmp_path / "trace"
    cli(
        "trace",
        "--set",
        "fs=1.5",
        "--set",
        "f0=4",
        "--transient",
        20,
        "--window",
        10,
        "--dt-out",
        0.05,
        "--lyapunov",
        "--out",
        out,
    )
    t = slidemap.trace(
        set={"fs": 1.5, "f0": 4.0}, transient=20.0, window=10.0, dt_out=0.05, lyapunov=True, progress=False
    )
    assert_frame_equal(t.samples, pd.read_csv(out / "trace.csv"), check_exact=True)
    assert_frame_equal(t.events, pd.read_csv(out / "events.csv"), check_exact=True)
    assert list(t.samples.columns) == ["t", "x1", "x2", "x3", "mode", "K1", "K2"]
    run = json.loads((out / "run.json").read_text())["summary"]
    for key in ["duty", "regime", "period", "lyap1", "events"]:
        assert t.summary[key] == run[key], key


def test_a_trace_kept_in_a_folder_has_the_cli_files(tmp_path):
    out = tmp_path / "kept"
    t = slidemap.trace(set={"fs": 2.5}, transient=6.0, window=3.0, out=out, progress=False)
    assert sorted(p.name for p in out.iterdir()) == [
        "events.csv",
        "phase.png",
        "run.json",
        "trace.csv",
        "trace.png",
    ]
    assert len(t.samples) == len(pd.read_csv(out / "trace.csv"))


def test_bifurcation_equals_the_cli_table(cli, tmp_path):
    out = tmp_path / "bif"
    cli(
        "bifurcation",
        "--param",
        "fs=0:3:12",
        *SHORT_CLI,
        "--out",
        out,
    )
    table = slidemap.bifurcation("fs=0:3:12", backend="cpu", transient=6.0, window=3.0, progress=False)
    assert_frame_equal(table, pd.read_csv(out / "bifurcation.csv"), check_exact=True)
    assert table.attrs["summary"]["instances"] == 12


def test_boundary_equals_the_cli_table(cli, tmp_path):
    out = tmp_path / "boundary"
    cli("boundary", "--param", "fs=1:3:8", "--backend", "cpu", "--transient", 6, "--window", 3, "--out", out)
    table = slidemap.boundary("fs=1:3:8", backend="cpu", transient=6.0, window=3.0, progress=False)
    expected = pd.read_csv(out / "boundary.csv")
    assert_frame_equal(table, expected, check_exact=True)
    assert table.attrs["summary"]["confirmed"] == len(expected)


def test_validate_equals_the_cli_report(cli, tmp_path):
    out = tmp_path / "validate"
    cli(
        "validate",
        "--x",
        "fs=1:3:3",
        "--y",
        "f0=2:5:2",
        "--no-paper-points",
        "--cpu-only",
        "--transient",
        6,
        "--window",
        3,
        "--out",
        out,
    )
    report = slidemap.validate(
        "fs=1:3:3", "f0=2:5:2", paper_points=False, cpu_only=True, transient=6.0, window=3.0, progress=False
    )
    assert_frame_equal(report["table"], pd.read_csv(out / "validate.csv"), check_exact=True)
    run = json.loads((out / "run.json").read_text())["summary"]
    assert report["passed"] == run["passed"] and report["failures"] == run["failures"]


def test_devices_lists_what_the_cli_lists(cli):
    listed = json.loads(cli("devices", "--json").stdout)
    assert slidemap.devices() == listed
