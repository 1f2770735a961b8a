"""Your own system from Python: a model written as a string, swept, opened
as xarray, traced, and refused with its line and column, equal to the
command line's files."""

import numpy as np
import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

import slidemap

#: A forced oscillator with dry friction (the shipped Coulomb model, cut
#: down), written here as text.
COULOMB = """
name = "Coulomb, from a string"
switching = "x2"

[time]
period = "2*pi/omega"

[[state]]
name = "x1"
unit = "m"

[[state]]
name = "x2"
unit = "m/s"

[[parameter]]
name = "omega"
default = 0.6
min = 0.0
positive = true

[[parameter]]
name = "F"
default = 0.2

[field]
minus = ["x2", "-x1 + cos(omega*t) + F"]
plus = ["x2", "-x1 + cos(omega*t) - F"]

[regimes]
minus = "back"
plus = "forth"
sliding = "stuck"
"""


def test_a_model_from_a_string_maps_and_opens_as_xarray(cli, tmp_path):
    model = slidemap.Model(COULOMB, name="coulomb")
    assert [s["name"] for s in model.states] == ["x1", "x2"]
    assert model.defaults == {"omega": 0.6, "F": 0.2}
    assert model.period == pytest.approx(2 * np.pi / 0.6)
    m = slidemap.sweep(
        ("F", 0.0, 1.2, 4),
        "omega=0.5:1.5:3",
        model=model,
        transient=60.0,
        window=20.0,
        progress=False,
    )
    ds = m.to_xarray()
    assert dict(ds.sizes) == {"omega": 3, "F": 4}
    assert ds.attrs["model_hash"] == model.hash and ds.attrs["model_text"] == model.text
    assert ds["x1_end"].attrs["units"] == "m"
    # CF attributes from the model: its symbols, units and words; the
    # regime as codes of its full category list, which plots as classes.
    assert (
        ds["F"].attrs["long_name"] == "F"
        and ds["share_sliding"].attrs["long_name"] == "share of the window in stuck"
    )
    assert all("long_name" in ds[v].attrs for v in [*ds.data_vars, *ds.coords])
    regime = ds["regime"]
    cats = regime.attrs["categories"]
    assert list(regime.attrs["flag_values"]) == list(range(len(cats)))
    assert regime.attrs["flag_meanings"].split() == [c.replace(" ", "_") for c in cats]
    # Each regime has a colour of its own, and the accessor names the
    # classes in the model's words.
    colours = regime.attrs["flag_colors"].split()
    assert len(colours) == len(cats) == len(set(colours))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    artist = regime.slidemap.plot(ax=ax)
    fig.canvas.draw()
    assert [t.get_text() for t in artist.colorbar.ax.get_yticklabels()] == cats
    plt.close(fig)
    # Friction above the forcing's amplitude holds the mass from the start
    # (the shares are sums of f32 steps); without friction it never stops.
    assert np.allclose(ds["share_sliding"].sel(F=1.2), 1.0, rtol=1e-6)
    assert (regime.sel(F=1.2) == cats.index("stuck")).all()
    assert (ds["share_sliding"].sel(F=0.0) == 0.0).all()
    assert (regime.sel(F=0.0) == cats.index("back + forth")).all()
    import matplotlib

    matplotlib.use("Agg")
    regime.plot()
    # The command line's map of the same file is the same table.
    path = tmp_path / "coulomb.toml"
    path.write_text(COULOMB)
    out = tmp_path / "map"
    cli("sweep", "--model", path, "--x", "F=0:1.2:4", "--y", "omega=0.5:1.5:3",
        "--transient", 60, "--window", 20, "--format", "csv", "--out", out)  # fmt: skip
    assert_frame_equal(m.to_pandas(), pd.read_csv(out / "map.csv"), check_exact=True, check_dtype=False)
    # open_map reads a model's folder back, CSV or Parquet (the default),
    # with its model from the text its run.json keeps.
    parquet = tmp_path / "parquet"
    cli("sweep", "--model", path, "--x", "F=0:1.2:4", "--y", "omega=0.5:1.5:3",
        "--transient", 60, "--window", 20, "--out", parquet)  # fmt: skip
    for folder in (out, parquet):
        opened = slidemap.open_map(folder)
        assert isinstance(opened, slidemap.ModelMap) and opened.model.hash == model.hash
        assert_frame_equal(opened.to_pandas(), m.to_pandas(), check_exact=True, check_dtype=False)


def test_a_model_trace_gives_its_states_and_switches():
    t = slidemap.trace(model=slidemap.Model("relay_feedback"), t_end=4.0, progress=False)
    assert list(t.samples.columns) == ["t", "x1", "x2", "x3", "side"]
    assert t.samples["side"].iloc[0] == "sliding"
    first = t.events.iloc[0]
    assert (first["from"], first["to"]) == ("sliding", "minus")
    assert first["x2"] == pytest.approx(-1.0, abs=1e-9)
    assert set(t.summary["shares"]) == {"u = +1", "u = −1", "sliding"}
    # A model stuck for ever: the direction across Σ is removed (-inf in
    # JSON is null), the stuck position is neutral.
    stuck = slidemap.trace(
        model=slidemap.Model(COULOMB),
        set={"F": 1.2},
        t_end=100.0,
        x0=[0.1, 0.0],
        lyapunov=True,
        progress=False,
    )
    assert stuck.summary["exponents"][0] == pytest.approx(0.0, abs=1e-9)
    assert stuck.summary["exponents"][1] == float("-inf")


def test_bad_models_are_refused_with_their_place():
    with pytest.raises(slidemap.SettingError, match=r"<model>:2:18: unknown symbol 'q'"):
        slidemap.Model(
            'name = "b"\nswitching = "x - q"\n[[state]]\nname = "x"\n[field]\nminus = ["1"]\nplus = ["-1"]\n'
        )
    with pytest.raises(slidemap.SettingError, match="must be a slidemap.Model"):
        slidemap.sweep("k=0:1:2", "k=0:1:2", model="not a model", progress=False)
    with pytest.raises(slidemap.SettingError, match="needs x and y"):
        slidemap.sweep(model=slidemap.Model(COULOMB), progress=False)
    with pytest.raises(slidemap.SettingError, match="unknown axis 'fs' of the model"):
        slidemap.sweep("fs=0:1:2", "F=0:1:2", model=slidemap.Model(COULOMB), progress=False)
    with pytest.raises(slidemap.SettingError, match="no parameter 'zeta'"):
        slidemap.sweep(
            "F=0:1:2", "omega=0.5:1:2", set={"zeta": 1.0}, model=slidemap.Model(COULOMB), progress=False
        )


def test_a_models_map_has_its_lyapunov_spectrum():
    ds = slidemap.sweep(
        ("F", 0.0, 1.2, 3),
        ("zeta", 0.1, 0.1, 1),
        model=slidemap.Model(
            COULOMB.replace(
                'name = "F"', 'name = "zeta"\ndefault = 0.0\n\n[[parameter]]\nname = "F"'
            ).replace("-x1 +", "-2*zeta*x2 - x1 +")
        ),
        transient=100.0,
        window=100.0,
        lyapunov=True,
        progress=False,
    ).to_xarray()
    # Without friction the damped oscillator's exponents are both -zeta;
    # stuck for ever, the direction across Σ is removed.
    assert np.allclose(ds["lyap1"].sel(F=0.0), -0.1, atol=1e-3)
    assert np.isneginf(ds["lyap2"].sel(F=1.2)).all()


def test_the_papers_model_files_run_compiled_like_the_papers_map():
    short = dict(transient=6.283185307179586, window=3.141592653589793, backend="cpu", progress=False)
    paper = slidemap.Model("relative_rotation")
    assert paper.compiled == "cubic"
    assert slidemap.Model("relative_rotation_deadzone").compiled == "deadzone"
    # One character more and the text runs at run time.
    assert slidemap.Model(paper.text + "\n# mine\n").compiled is None
    plain = slidemap.sweep("fs=0:3:6", "f0=2:5:4", **short).to_xarray()
    ran = slidemap.sweep("fs=0:3:6", "f0=2:5:4", model=paper, **short)
    assert isinstance(ran, slidemap.Map)
    for name in plain.data_vars:
        assert np.array_equal(ran.to_xarray()[name].values, plain[name].values), name
    with pytest.raises(slidemap.SettingError, match="run compiled"):
        slidemap.sweep("fs=0:3:6", "f0=2:5:4", model=paper, out="somewhere", **short)
    # A setting only the run-time path has takes it there.
    assert isinstance(
        slidemap.sweep("fs=0:3:6", "f0=2:5:4", model=paper, period_max=8, **short), slidemap.ModelMap
    )


def test_every_study_takes_a_model():
    belt = slidemap.Model("stribeck_belt")
    diagram = slidemap.bifurcation("omega=0.9:1.1:3", model=belt, transient=30.0, window=30.0, progress=False)
    assert list(diagram.columns) == ["omega", "t", "x1", "x2", "side"]
    assert sorted(diagram["omega"].unique()) == pytest.approx([0.9, 1.0, 1.1])
    # The Coulomb oscillator from rest sticks for good once F exceeds the
    # forcing's amplitude a = 1.
    found = slidemap.boundary(
        "F=0.5:1.5:6", model=slidemap.Model("coulomb_oscillator"), transient=30.0, window=30.0, progress=False
    )
    last = found.iloc[-1]
    assert last["to"] == "stick"
    assert last["lo"] <= 1.0 <= last["hi"]
    report = slidemap.validate(
        "epsilon=0.1:0.3:2", "omega=1:1.1:2", model=belt, transient=30.0, window=30.0, progress=False
    )
    assert report["passed"], report["failures"]
    assert len(report["table"]) == 4
    # Over a map: every row's stick at F = a = 1, whatever omega.
    plane = slidemap.boundary(
        "F=0.6:1.4:5", y="omega=0.5:1:2", model=slidemap.Model("coulomb_oscillator"), progress=False
    )
    assert list(plane.columns) == ["F", "omega", "along", "lo", "hi", "from", "to"]
    stick = plane[(plane["to"] == "stick") & (plane["along"] == "F")]
    assert sorted(stick["omega"]) == [0.5, 1.0]
    assert ((stick["lo"] <= 1.0) & (stick["hi"] >= 1.0)).all()
