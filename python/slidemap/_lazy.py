"""A map opened lazily (``open_map(path, chunks=...)``): an xarray Dataset
whose variables are dask arrays. Each chunk is a band of the map's rows
along y, read from map.parquet by pyarrow only when a computation needs
it, and checked to hold the cells its place in the table says; so a map
larger than memory can be reduced or sliced."""

from __future__ import annotations

from pathlib import Path
from typing import Any, List, Mapping, Optional, Union

import numpy as np

#: Cells a chunk aims at with ``chunks="auto"``: a row group's worth.
AUTO_CELLS = 1 << 20

Chunks = Union[int, str, Mapping[str, Any]]


def rows_per_chunk(chunks: Chunks, x: str, y: str, nx: int, ny: int) -> int:
    """The map rows (along ``y``) of a chunk, from ``chunks``: a count of
    rows, ``"auto"`` (about a row group, 2**20 cells), or a mapping in
    xarray's way (``{y: rows}``; ``x`` only as a whole row: -1 or ``nx``)."""
    if isinstance(chunks, Mapping):
        unknown = sorted(set(chunks) - {x, y})
        if unknown:
            raise ValueError(
                f"chunks names {', '.join(map(repr, unknown))}, not an axis of this map ({x}, {y})"
            )
        if chunks.get(x, -1) not in (-1, nx, None):
            raise ValueError(
                f"chunks={{{x!r}: {chunks[x]!r}}}: a chunk holds whole rows along {x} ({nx} cells, or -1), "
                "as the table stores the map row by row"
            )
        chunks = chunks.get(y, "auto")
    if chunks == "auto":
        return max(1, min(ny, AUTO_CELLS // max(nx, 1)))
    if chunks == -1 or chunks is None:
        return max(ny, 1)
    if isinstance(chunks, (bool, float)) or not isinstance(chunks, (int, np.integer)) or chunks < 1:
        raise ValueError(
            f"chunks={chunks!r}: give a number of rows (at least 1), -1, 'auto', or {{{y!r}: rows}}"
        )
    return int(chunks)


def parts(path: str) -> List[str]:
    """The files of table ``path``: itself, or where it is a Parquet
    dataset (a folder, as a map of more than 2**27 cells is written) its
    part files in order."""
    p = Path(path)
    if not p.is_dir():
        return [path]
    return [str(f) for f in sorted(p.glob("part-[0-9][0-9][0-9][0-9][0-9].parquet"))]


def read_band(path: str, name: str, y0: int, y1: int, nx: int, categories: Optional[List[str]], dtype):
    """Rows ``y0`` to ``y1`` (along y) of column ``name`` of map.parquet
    ``path``, as a 2-D array: the categories' codes (int16) for a
    categorical column. Refuses rows that are not of the cells their place
    names (a table not in the map's row order), naming the first."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    start, stop = y0 * nx, y1 * nx
    pieces, first = [], 0
    for part in parts(path):
        with pq.ParquetFile(part) as f:
            meta = f.metadata
            sizes = [meta.row_group(g).num_rows for g in range(meta.num_row_groups)]
            offsets = first + np.cumsum([0] + sizes)
            groups = [g for g in range(len(sizes)) if offsets[g] < stop and offsets[g + 1] > start]
            if groups:
                table = f.read_row_groups(groups, columns=[name, "ix", "iy"])
                lo, hi = int(offsets[groups[0]]), int(offsets[groups[-1] + 1])
                pieces.append(table.slice(max(start - lo, 0), min(stop, hi) - max(start, lo)))
            first = int(offsets[-1])
    table = pa.concat_tables(pieces) if pieces else None
    if table is None or table.num_rows != stop - start:
        raise ValueError(f"{path}: it ends before row {stop} of the map's {y1} rows of {nx} cells")
    ix, iy = (table.column(c).to_numpy() for c in ("ix", "iy"))
    want_x, want_y = np.tile(np.arange(nx), y1 - y0), np.repeat(np.arange(y0, y1), nx)
    wrong = np.flatnonzero((ix != want_x) | (iy != want_y))
    if wrong.size:
        k = int(wrong[0])
        raise ValueError(
            f"{path}: row {start + k} holds cell ({ix[k]}, {iy[k]}), where the map's row order has "
            f"({want_x[k]}, {want_y[k]}); open it without chunks= to place every row by its cell"
        )
    column = table.column(name)
    if categories is None:
        values = column.to_numpy().astype(dtype, copy=False)
    else:
        values = np.concatenate([codes(path, name, c, categories) for c in column.chunks])
    return values.reshape(y1 - y0, nx)


def codes(path: str, name: str, chunk, categories: List[str]) -> np.ndarray:
    """A categorical column's chunk as codes into ``categories`` (int16);
    a text outside them is refused by name."""
    if hasattr(chunk, "dictionary"):
        names, indices = chunk.dictionary.to_pylist(), chunk.indices.to_numpy(zero_copy_only=False)
    else:
        names, indices = chunk.to_pylist(), np.arange(len(chunk))
    code = {c: k for k, c in enumerate(categories)}
    lookup = np.array([code.get(n, -1) for n in names], dtype=np.int16)
    found = lookup[indices]
    if (found < 0).any():
        raise ValueError(
            f"{path}: column {name} holds {names[indices[np.argmax(found < 0)]]!r}, not one of its categories"
        )
    return found


def open_dataset(path: Path, chunks: Chunks, m, x_values: np.ndarray, y_values: np.ndarray):
    """The lazy Dataset of map ``m`` (a :class:`Map` or :class:`ModelMap`
    of the folder's layout, holding no row), its table ``path``."""
    try:
        import dask
        import dask.array as da
        import pyarrow  # noqa: F401
    except ImportError as e:
        raise ImportError(
            f"open_map(..., chunks=...) needs dask and pyarrow ({e.name} is missing): "
            "pip install 'slidemap[lazy]'"
        ) from None
    ny, nx = m.shape
    rows = rows_per_chunk(chunks, m.x, m.y, nx, ny)
    table = str(path)

    def values(name: str):
        dtype = m._dtype(name)
        categories = m.categories.get(name)
        bands = [
            da.from_delayed(
                dask.delayed(read_band, pure=True)(
                    table, name, y0, min(y0 + rows, ny), nx, categories, dtype
                ),
                shape=(min(y0 + rows, ny) - y0, nx),
                dtype=dtype,
            )
            for y0 in range(0, ny, rows)
        ]
        return da.concatenate(bands, axis=0)

    return m._dataset(values, x_values, y_values)
