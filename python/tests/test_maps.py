"""Maps from Python equal the command line's, value for value, and read
themselves: xarray coordinates, fixed categories, schema metadata."""

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import SHORT_CLI, SMALL

import slidemap


def same_values(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal value for value; floats by their bits (NaN and -inf included)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind == "f":
        return a.dtype == b.dtype and np.array_equal(a.view(np.uint64), b.view(np.uint64))
    return a.dtype == b.dtype and np.array_equal(a, b)


def assert_equals_table(m: slidemap.Map, path) -> None:
    """`m` holds exactly the columns and values of the Parquet table `path`."""
    table = pq.read_table(path)
    assert m.columns == table.column_names
    for name in table.column_names:
        column = table.column(name)
        if name in m.categories:
            expected = np.asarray(column.to_pylist(), dtype=object)
            assert np.array_equal(m[name].ravel(), expected), name
        else:
            assert same_values(m[name].ravel(), column.to_numpy()), name


@pytest.mark.parametrize(
    "precision, lyapunov, backend",
    [("f32", False, "cpu"), ("f64", True, "cpu"), ("f32", True, "gpu")],
)
def test_sweep_equals_the_cli_map(cli, tmp_path, precision, lyapunov, backend):
    if backend == "gpu" and not slidemap.devices():
        pytest.skip("no GPU adapter")
    x, y = "fs=0.5:3:7", "f0=2:5:5"
    out = tmp_path / "map"
    args = ["sweep", "--x", x, "--y", y, "--backend", backend, "--precision", precision]
    args += ["--transient", 6, "--window", 3, "--out", out] + (["--lyapunov"] if lyapunov else [])
    cli(*args)
    m = slidemap.sweep(x, y, backend=backend, precision=precision, lyapunov=lyapunov, **SMALL)
    assert_equals_table(m, out / "map.parquet")
    if lyapunov:
        # The stuck directions' exponents are -inf: compared by bits above.
        assert np.isneginf(m["lyap3"]).any()


def test_a_basin_map_equals_the_cli_map(cli, tmp_path):
    out = tmp_path / "basin"
    cli(
        "sweep",
        "--x",
        "x2_0=-5:15:6",
        "--y",
        "x3_0=-5:15:4",
        "--set",
        "fs=2.55",
        "--set",
        "f0=2",
        *SHORT_CLI,
        "--out",
        out,
    )
    m = slidemap.sweep(
        "x2_0=-5:15:6", ("x3_0", -5.0, 15.0, 4), set={"fs": 2.55, "f0": 2.0}, backend="cpu", **SMALL
    )
    assert_equals_table(m, out / "map.parquet")
    assert m.categories["attractor"][-2:] == ["other", "diverged"]


def test_coordinates_are_the_axis_values():
    m = slidemap.sweep(("fs", 0.25, 2.75, 9), "f0=2:5:4", backend="cpu", **SMALL)
    ds = m.to_xarray()
    assert ds[m.y].dims == ("f0",) and ds["duty"].dims == ("f0", "fs")
    # The axis's values: start + (end - start) i / (count - 1), both ends included.
    fs = [0.25 + (2.75 - 0.25) * i / 8 for i in range(9)]
    f0 = [2.0 + (5.0 - 2.0) * i / 3 for i in range(4)]
    assert ds["fs"].values.tolist() == fs and ds["f0"].values.tolist() == f0
    assert m["duty"].shape == (4, 9)
    # Each cell's parameters are its coordinates.
    assert np.array_equal(m["fs"], np.broadcast_to(np.array(fs), (4, 9)))
    assert set(m.observables) <= set(ds.data_vars) and set(ds.data_vars) == set(m.observables)
    assert ds.attrs["backend"] == "cpu-f32" and ds.attrs["version"] == slidemap.__version__
    assert json.loads(ds.attrs["slidemap_config"])["grid"]["x"]["count"] == 9


def test_categories_are_fixed_and_maps_concatenate():
    stick = slidemap.sweep("fs=2.9:3:2", "f0=2:2.1:2", backend="cpu", **SMALL)
    contact = slidemap.sweep("fs=0:0.1:2", "f0=4.9:5:2", backend="cpu", **SMALL)
    assert set(stick["regime"].ravel()) != set(contact["regime"].ravel())
    a, b = stick.to_pandas(), contact.to_pandas()
    assert list(a.regime.cat.categories) == ["no_contact", "slip", "stick_slip", "stick", "diverged"]
    both = pd.concat([a, b])
    assert isinstance(both.regime.dtype, pd.CategoricalDtype)
    ds = stick.to_xarray()
    assert ds["regime"].attrs["flag_meanings"].split() == stick.categories["regime"]
    cats = np.asarray(stick.categories["regime"], dtype=object)
    assert np.array_equal(cats[ds["regime"].values], stick["regime"])


def test_open_map_of_a_merged_four_shard_folder_equals_an_in_process_sweep(cli, tmp_path):
    out = tmp_path / "sharded"
    args = [
        "--x",
        "fs=0:3:9",
        "--y",
        "f0=2:5:7",
        "--tile",
        3,
        *SHORT_CLI,
        "--out",
        out,
    ]
    for shard in range(4):
        cli("sweep", *args, "--shard", f"{shard}/4")
    cli("merge", out)
    opened = slidemap.open_map(out)
    computed = slidemap.sweep("fs=0:3:9", "f0=2:5:7", backend="cpu", **SMALL)
    assert opened.columns == computed.columns and opened.shape == computed.shape == (7, 9)
    for name in opened.columns:
        assert (
            same_values(opened[name], computed[name])
            if name not in opened.categories
            else np.array_equal(opened[name], computed[name])
        ), name
    # The same map; only the tiling (which does not change a number) differs.
    assert {**opened.config, "tile": None} == {**computed.config, "tile": None}
    assert opened.to_xarray().equals(computed.to_xarray())


def test_a_map_pyarrow_rewrote_opens_as_the_original(cli, tmp_path):
    """The library's Parquet reader against another writer: pyarrow's, with
    small row groups, data pages v2, plain and dictionary encodings."""
    out = tmp_path / "map"
    cli("sweep", "--x", "fs=1:2.5:6", "--y", "f0=2:4:5", *SHORT_CLI, "--out", out)
    original = slidemap.open_map(out)
    table = pq.read_table(out / "map.parquet")
    for options in [
        dict(row_group_size=7, data_page_version="2.0", use_dictionary=["regime"]),
        dict(row_group_size=1000, use_dictionary=False, compression="none"),
    ]:
        copy = tmp_path / "copy"
        copy.mkdir(exist_ok=True)
        pq.write_table(table, copy / "map.parquet", **options)
        opened = slidemap.open_map(copy)
        assert opened.columns == original.columns, options
        for name in opened.columns:
            assert (
                same_values(opened[name], original[name])
                if name not in opened.categories
                else np.array_equal(opened[name], original[name])
            ), (name, options)


def test_every_reader_sees_the_metadata(cli, tmp_path):
    out = tmp_path / "map"
    cli(
        "sweep",
        "--x",
        "fs=1:2:3",
        "--y",
        "f0=2:3:2",
        *SHORT_CLI,
        "--out",
        out,
    )
    meta = pq.read_schema(out / "map.parquet").metadata
    assert meta[b"slidemap.x"] == b"fs" and meta[b"slidemap.y"] == b"f0"
    assert json.loads(meta[b"slidemap.config"])["grid"]["y"]["name"] == "f0"
    assert json.loads(meta[b"slidemap.categories"])["regime"][0] == "no_contact"
    assert pq.read_table(out / "map.parquet").schema.metadata[b"slidemap.x"] == b"fs"
    # The Arrow schema (ARROW:schema) gives Arrow readers the types the
    # Parquet ones alone do not, and the same metadata as the footer's.
    schema = pq.read_schema(out / "map.parquet")
    assert str(schema.field("ix").type) == "uint32"
    assert str(schema.field("period").type) == "uint32"
    assert str(schema.field("duty").type) == "double"
    assert str(schema.field("diverged").type) == "bool"
    assert str(schema.field("regime").type) == "dictionary<values=string, indices=int8, ordered=0>"
    assert not any(f.nullable for f in schema)
    footer = pq.ParquetFile(out / "map.parquet").metadata.metadata
    assert {k: v for k, v in footer.items() if k != b"ARROW:schema"} == dict(meta)


def test_progress_counts_up_to_the_total():
    heard = []
    slidemap.sweep(
        "fs=1:2:4",
        "f0=2:3:4",
        backend="cpu",
        transient=6.0,
        window=3.0,
        progress=lambda stage, done, total: heard.append((stage, done, total)),
    )
    assert heard and heard[-1][0] == "sweep" and heard[-1][1] == heard[-1][2] > 0
    assert all(a[1] <= b[1] for a, b in zip(heard, heard[1:]))
    # A tqdm bar, where tqdm is installed, draws without a word on stdout.
    slidemap.sweep("fs=1:2:2", "f0=2:3:2", backend="cpu", transient=6.0, window=3.0, progress=True)


def test_the_datasets_variables_and_coordinates_carry_cf_names_and_units():
    ds = slidemap.sweep(
        "fs=0:3:4", "f0=2:5:3", transient=6.3, window=3.2, backend="cpu", progress=False
    ).to_xarray()
    assert ds["fs"].attrs == {"long_name": "fₛ", "units": "1/s²"}
    assert ds["f0"].attrs["units"] == "1/s²"
    assert ds["duty"].attrs["long_name"] == "share of the window in stick"
    assert "units" not in ds["duty"].attrs
    # x₁ is the relative angle in units of the half backlash: no unit.
    assert ds["x1_max"].attrs == {"long_name": "largest of x₁ over the window"}
    assert ds["regime"].attrs["long_name"] == "regime over the window"
    assert ds["regime"].attrs["flag_meanings"].split() == ds["regime"].attrs["categories"]


def test_the_regime_plots_as_named_classes_in_its_figures_colours():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = slidemap.sweep(
        "fs=0:3:6", "f0=2:5:5", transient=6.3, window=3.2, backend="cpu", progress=False
    ).to_xarray()
    regime = ds["regime"]
    # The book's regime colours (the Okabe–Ito palette), by name.
    book = {
        "no_contact": "#bbbbbb",
        "slip": "#0072b2",
        "stick_slip": "#e69f00",
        "stick": "#d55e00",
        "diverged": "#000000",
    }
    names = regime.attrs["categories"]
    assert regime.attrs["flag_colors"].split() == [book[n] for n in names]
    fig, ax = plt.subplots()
    artist = regime.slidemap.plot(ax=ax)
    fig.canvas.draw()
    labels = [t.get_text() for t in artist.colorbar.ax.get_yticklabels()]
    assert labels == names
    # Each cell is drawn in its own regime's colour (the mesh's cells are
    # the array's, rows along y).
    drawn = artist.get_facecolors()
    codes = regime.values.ravel()
    assert len(drawn) == codes.size
    hexes = [matplotlib.colors.to_hex(c) for c in drawn]
    assert hexes == [book[names[k]] for k in codes]
    assert len(set(codes)) >= 2, "a map of one regime shows nothing"
    plt.close(fig)
    # A variable without classes is drawn as xarray draws it.
    fig, ax = plt.subplots()
    assert ds["duty"].slidemap.plot(ax=ax).colorbar.ax.get_ylabel() == ds["duty"].attrs["long_name"]
    plt.close(fig)
