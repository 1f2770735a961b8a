"""A two-parameter map held in memory: its table's columns as numpy
arrays, as an xarray Dataset, or as a pandas DataFrame."""

from __future__ import annotations

import json
from typing import Any, Dict, List, Tuple

import numpy as np

#: The table's leading columns: the cell's indices, the 15 parameters and
#: the initial state. Every later column is an observable.
_INDEX_COLUMNS = 2
_PARAMETER_COLUMNS = 15
_STATE_COLUMNS = 3


class Map:
    """A finished map over two parameters (or two components of the
    initial state, a basin map), one cell per instance.

    ``map[name]`` is the 2-D array of a column, rows along ``y`` and
    columns along ``x`` (a categorical column as its category names).
    :meth:`to_xarray` and :meth:`to_pandas` give the whole map.
    """

    def __init__(self, raw: Dict[str, Any]):
        self._columns: Dict[str, np.ndarray] = dict(raw["columns"])
        self._order: List[str] = [name for name, _ in raw["columns"]]
        #: Each categorical column's full category list, in code order.
        self.categories: Dict[str, List[str]] = dict(raw["categories"])
        #: The colour its figure gives each category, as ``#rrggbb``.
        self.colours: Dict[str, List[str]] = dict(raw.get("colours", {}))
        #: The table's key-value metadata, as map.parquet holds it.
        self.metadata: Dict[str, str] = dict(raw["metadata"])
        #: Each column's CF-style long_name and units.
        self._column_attrs: Dict[str, Dict[str, str]] = dict(raw.get("attrs", {}))
        #: The configuration that determines the map's numbers.
        self.config: Dict[str, Any] = json.loads(self.metadata["slidemap.config"])
        x, y = raw["axes"]
        #: The parameter (or state component) along each axis.
        self.x: str = x
        self.y: str = y
        #: (rows, columns): the counts along y and x.
        self.shape: Tuple[int, int] = tuple(raw["shape"])
        #: The backend that computed the map (``cpu`` or ``wgpu``), and its
        #: device and seconds where this process computed it.
        self.backend: str = raw["backend"]
        self.device = raw["device"]
        self.seconds = raw["seconds"]

    @property
    def columns(self) -> List[str]:
        """Every column of the table, in its order."""
        return list(self._order)

    @property
    def observables(self) -> List[str]:
        """The observable columns (after the indices, parameters and initial state)."""
        return self._order[_INDEX_COLUMNS + _PARAMETER_COLUMNS + _STATE_COLUMNS :]

    @property
    def x_values(self) -> np.ndarray:
        """The values along x."""
        return self._columns[self.x][: self.shape[1]]

    @property
    def y_values(self) -> np.ndarray:
        """The values along y."""
        return self._columns[self.y][:: self.shape[1]]

    def codes(self, name: str) -> np.ndarray:
        """A categorical column's codes into ``categories[name]``, as a 2-D array."""
        if name not in self.categories:
            raise KeyError(f"{name!r} is not a categorical column of this map")
        return self._columns[name].reshape(self.shape)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._columns:
            raise KeyError(f"{name!r} is not a column of this map (it has {', '.join(self._order)})")
        values = self._columns[name]
        if name in self.categories:
            values = np.asarray(self.categories[name], dtype=object)[values]
        return values.reshape(self.shape)

    def __contains__(self, name: object) -> bool:
        return name in self._columns

    def __repr__(self) -> str:
        ny, nx = self.shape
        return (
            f"<slidemap.Map {self.x} x {self.y}, {nx} x {ny} cells, "
            f"{len(self.observables)} observables, {self.backend}>"
        )

    def _attrs(self) -> Dict[str, Any]:
        config = self.config
        return {
            "x": self.x,
            "y": self.y,
            "version": config["version"],
            "backend": self.backend,
            "precision": config["precision"],
            "lyapunov": int(config["lyapunov"]),
            "hash": self.metadata.get("slidemap.hash", ""),
            "slidemap_config": self.metadata["slidemap.config"],
            **({"device": self.device} if self.device else {}),
        }

    def to_xarray(self):
        """The map as an ``xarray.Dataset``: dimensions named after the
        axes with their values as coordinates, one data variable per
        observable. Every variable and coordinate has the CF attributes
        ``long_name`` (its symbol, or in words what it is) and ``units``
        where it has one. A categorical variable holds codes, with its full
        category list in the CF attributes ``flag_values`` and
        ``flag_meanings``, and its figure's colours in ``flag_colors``, so
        that ``ds["regime"].slidemap.plot()`` draws the named classes; the
        configuration, version and backend are in ``attrs``."""
        return self._dataset(self._values, self.x_values, self.y_values)

    def _values(self, name: str) -> np.ndarray:
        """Observable ``name`` as the Dataset holds it: a categorical one's
        codes as int16, any other as its column."""
        if name in self.categories:
            return self.codes(name).astype(np.int16)
        return self._columns[name].reshape(self.shape)

    def _dtype(self, name: str) -> np.dtype:
        """The type of observable ``name``'s values in the Dataset."""
        return np.dtype(np.int16) if name in self.categories else self._columns[name].dtype

    def _dataset(self, values, x_values: np.ndarray, y_values: np.ndarray):
        """The Dataset of :meth:`to_xarray`, each observable's 2-D values
        from ``values(name)`` (numpy, or dask for a lazy map)."""
        import xarray as xr

        from . import _plot  # noqa: F401  (the .slidemap accessor)

        dims = (self.y, self.x)
        data = {}
        for name in self.observables:
            attrs = dict(self._column_attrs.get(name, {}))
            if name in self.categories:
                cats = self.categories[name]
                attrs.update(
                    flag_values=np.arange(len(cats), dtype=np.int16),
                    flag_meanings=" ".join(cats),
                    categories=list(cats),
                )
                if name in self.colours:
                    attrs["flag_colors"] = " ".join(self.colours[name])
            data[name] = (dims, values(name), attrs)
        coords = {
            axis: (axis, values.copy(), dict(self._column_attrs.get(axis, {})))
            for axis, values in ((self.x, x_values), (self.y, y_values))
        }
        return xr.Dataset(data, coords=coords, attrs=self._attrs())

    def to_pandas(self):
        """The map's table as a ``pandas.DataFrame``, one row per cell in
        the table's order and every column of it; categorical columns are
        ``pandas.Categorical`` with their full category list, so that maps
        concatenate. The attributes of :meth:`to_xarray` are in ``attrs``."""
        import pandas as pd

        frame = {}
        for name in self._order:
            values = self._columns[name]
            if name in self.categories:
                frame[name] = pd.Categorical.from_codes(values.astype(np.int64), self.categories[name])
            else:
                frame[name] = values
        df = pd.DataFrame(frame)
        df.attrs.update(self._attrs())
        return df
