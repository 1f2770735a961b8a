"""Maps opened lazily (``open_map(path, chunks=...)``): the Dataset of
``to_xarray()`` as dask arrays, equal to it once computed; rows out of the
map's order refused; and a map larger than the memory the process may
use, reduced and sliced under that limit."""

import json
import os
import subprocess
import sys

import dask.array as da
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import xarray as xr
from conftest import SHORT_CLI

import slidemap


@pytest.fixture(scope="module")
def folders(cli, tmp_path_factory):
    """A paper map with the spectrum, a basin map and a model map, in tiles."""
    root = tmp_path_factory.mktemp("lazy")
    cli(
        "sweep",
        "--x",
        "fs=0.5:3:9",
        "--y",
        "f0=2:5:7",
        "--lyapunov",
        "--tile",
        4,
        *SHORT_CLI,
        "--out",
        root / "p",
    )
    cli(
        "sweep",
        "--x",
        "x2_0=-5:15:6",
        "--y",
        "x3_0=-5:15:5",
        "--attractors",
        3,
        *SHORT_CLI,
        "--out",
        root / "b",
    )
    cli(
        "sweep",
        "--model",
        "coulomb_oscillator",
        "--x",
        "omega=0.2:2:9",
        "--y",
        "F=0:1:7",
        "--tile",
        4,
        "--backend",
        "cpu",
        "--out",
        root / "m",
    )
    return root


@pytest.mark.parametrize("name", ["p", "b", "m"])
@pytest.mark.parametrize("chunks", [3, "auto", {"f0": 2}, -1])
def test_a_lazy_map_computes_to_the_eager_one(folders, name, chunks):
    path = folders / name
    eager = slidemap.open_map(path).to_xarray()
    ny = eager.sizes[eager.attrs["y"]]
    rows = {"3": 3, "auto": ny, "-1": ny}.get(str(chunks), 2)
    if isinstance(chunks, dict):
        chunks = {eager.attrs["y"]: 2}
    lazy = slidemap.open_map(path, chunks=chunks)
    first = next(iter(lazy.data_vars))
    assert isinstance(lazy[first].data, da.Array)
    assert lazy[first].chunks[0][0] == rows
    xr.testing.assert_identical(lazy.compute(), eager)
    for v in eager.data_vars:
        assert lazy[v].dtype == eager[v].dtype, v


def test_rows_out_of_the_maps_order_are_refused_lazily(folders, tmp_path):
    """The eager reader places rows by their cells; the lazy one reads
    bands by position, so it refuses a table whose rows are elsewhere."""
    import shutil

    moved = tmp_path / "moved"
    shutil.copytree(folders / "p", moved)
    table = pq.read_table(moved / "map.parquet")
    order = np.arange(table.num_rows)
    order[[10, 11]] = order[[11, 10]]
    pq.write_table(table.take(pa.array(order)), moved / "map.parquet")
    eager = slidemap.open_map(moved).to_xarray()
    xr.testing.assert_identical(eager, slidemap.open_map(folders / "p").to_xarray())
    lazy = slidemap.open_map(moved, chunks=2)
    with pytest.raises(
        ValueError, match=r"row 10 holds cell \(2, 1\), where the map's row order has \(1, 1\)"
    ):
        lazy.duty.compute()


def test_bad_chunks_are_refused_by_name(folders):
    for bad, needle in [
        (0, "chunks=0"),
        (2.5, "chunks=2.5"),
        ({"fs": 3}, "a chunk holds whole rows along fs"),
        ({"omega": 3}, "'omega', not an axis of this map"),
    ]:
        with pytest.raises(ValueError, match=needle):
            slidemap.open_map(folders / "p", chunks=bad)


LIMITED = """
import json, resource, sys
limit = int(sys.argv[2]) << 20
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
import slidemap
if sys.argv[3] == "eager":
    slidemap.open_map(sys.argv[1])
    sys.exit(0)
ds = slidemap.open_map(sys.argv[1], chunks="auto")
mean = float(ds.duty.mean().compute())
region = ds.sel(fs=slice(1.0, 1.5), f0=slice(4.0, 4.2)).regime.compute()
print(json.dumps({"mean": mean, "region": region.values.tolist(),
                  "peak_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


def test_a_map_larger_than_the_memory_allowed_is_reduced_and_sliced(cli, tmp_path):
    """A 4096 x 1024 map (its table's 32 columns take 1 GiB in memory)
    under 600 MiB of address space: the eager open fails there, the lazy
    one computes the mean duty and a region's regimes, equal to pyarrow's
    reading of those columns alone."""
    out = tmp_path / "big"
    cli(
        "sweep",
        "--x",
        "fs=0:3:4096",
        "--y",
        "f0=2:5:1024",
        "--transient",
        4,
        "--window",
        2,
        "--steps-per-period",
        16,
        "--tile",
        "1024x256",
        "--backend",
        "cpu",
        "--out",
        out,
    )
    limit_mib = 600
    table = pq.read_table(out / "map.parquet", columns=["ix", "iy", "fs", "f0", "duty", "regime"])
    columns = len(pq.read_schema(out / "map.parquet").names)
    assert table.num_rows * columns * 8 > 1.5 * (limit_mib << 20)
    env = dict(os.environ, MALLOC_ARENA_MAX="1")

    def limited(mode):
        return subprocess.run(
            [sys.executable, "-c", LIMITED, str(out), str(limit_mib), mode],
            capture_output=True,
            text=True,
            env=env,
        )

    assert limited("eager").returncode != 0, "the whole map fit under the limit"
    done = limited("lazy")
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)
    ix, iy = (table.column(c).to_numpy() for c in ("ix", "iy"))
    duty = np.empty((1024, 4096))
    duty[iy, ix] = table.column("duty").to_numpy()
    assert got["mean"] == pytest.approx(duty.mean(), rel=1e-12, abs=1e-15)
    cats = slidemap.open_map(out, chunks="auto").regime.attrs["categories"]
    regime = np.empty((1024, 4096), dtype=object)
    regime[iy, ix] = table.column("regime").to_pylist()
    fs, f0 = np.empty(4096), np.empty(1024)
    fs[ix], f0[iy] = table.column("fs").to_numpy(), table.column("f0").to_numpy()
    sel = regime[np.ix_((f0 >= 4.0) & (f0 <= 4.2), (fs >= 1.0) & (fs <= 1.5))]
    assert sel.size > 10_000 and len(set(sel.ravel())) == 3
    assert np.array_equal(np.asarray(cats, dtype=object)[np.asarray(got["region"])], sel)


@pytest.mark.parametrize("name", ["p", "m"])
def test_a_map_written_as_a_parquet_dataset_opens_lazily(cli, folders, tmp_path, name):
    """``merge --file-rows`` writes map.parquet as a folder of part files:
    pandas reads it as the one-file table, and the lazy open computes to
    the eager open of that table."""
    import shutil

    import pandas as pd

    parted = tmp_path / "parted"
    shutil.copytree(folders / name, parted)
    cli("merge", parted, "--file-rows", 20)
    assert sorted(p.name for p in (parted / "map.parquet").iterdir()) == [
        f"part-{k:05}.parquet" for k in range(4)
    ]
    pd.testing.assert_frame_equal(
        pd.read_parquet(parted / "map.parquet"), pd.read_parquet(folders / name / "map.parquet")
    )
    eager = slidemap.open_map(folders / name).to_xarray()
    for chunks in (2, "auto"):
        xr.testing.assert_identical(slidemap.open_map(parted, chunks=chunks).compute(), eager)
    with pytest.raises(slidemap.errors.Error, match="it is a Parquet dataset"):
        slidemap.open_map(parted)
