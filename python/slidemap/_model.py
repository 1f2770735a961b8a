"""Your own Filippov system from Python: a model file (or its text) read
and checked as :class:`Model`, and the map of a model as :class:`ModelMap`,
its table's columns as numpy arrays, an xarray Dataset or a DataFrame."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

from . import _slidemap


class Model:
    """A Filippov system read from a model file, or from the same TOML
    text: its states, parameters, switching function and two fields, with
    everything else derived. ``Model(source)`` takes a path to a file, the
    name of a shipped model (``"stribeck_belt"``) or the text itself. A bad
    model raises :class:`SettingError` with its line and column. ::

        m = slidemap.Model('''
        name = "relay"
        switching = "x"
        [[state]]
        name = "x"
        [field]
        minus = ["1"]
        plus = ["-1"]
        ''')
    """

    def __init__(self, source: Union[str, Path], *, name: str = "model"):
        if isinstance(source, Path) or ("\n" not in str(source) and Path(str(source)).is_file()):
            native = _slidemap.NativeModel.read(Path(source))
        elif "\n" not in str(source) and _slidemap.NativeModel.shipped(str(source)) is not None:
            native = _slidemap.NativeModel.shipped(str(source))
        else:
            native = _slidemap.NativeModel.parse(str(source), name)
        self._native = native
        info: Dict[str, Any] = json.loads(native.describe())
        #: The short name (a file's stem, a shipped model's name, or ``name``).
        self.id: str = info["id"]
        #: The model's title, and where it comes from.
        self.name: str = info["name"]
        self.source: str = info["source"]
        #: The model file's text, and its hash (records keep both).
        self.text: str = info["text"]
        self.hash: str = info["hash"]
        #: Each state's name, symbol and unit; the start state.
        self.states: List[Dict[str, str]] = info["states"]
        self.start: List[float] = info["start"]
        #: Each parameter's name, symbol, unit, default and bounds.
        self.parameters: List[Dict[str, Any]] = info["parameters"]
        #: The words for the minus side, the plus side and sliding.
        self.regimes: Dict[str, str] = info["regimes"]
        #: The forcing period at the defaults, or None (autonomous).
        self.period = info["period"]
        #: For the paper's two files, unchanged: the backlash law ("cubic"
        #: or "deadzone") of the built-in engine they run on, compiled;
        #: None for any other model, which runs on the run-time path.
        self.compiled: Optional[str] = info["compiled"]

    @classmethod
    def shipped(cls, name: str) -> "Model":
        """A model that ships with slidemap: ``relative_rotation``,
        ``relative_rotation_deadzone``, ``coulomb_oscillator``,
        ``stribeck_belt`` or ``relay_feedback``."""
        if _slidemap.NativeModel.shipped(name) is None:
            from .errors import SettingError

            raise SettingError(f"model {name!r} is not a shipped model")
        return cls(name)

    @property
    def defaults(self) -> Dict[str, float]:
        """Every parameter's default."""
        return {p["name"]: p["default"] for p in self.parameters}

    def __repr__(self) -> str:
        states = ", ".join(s["name"] for s in self.states)
        return f"<slidemap.Model {self.id}: {self.name}; states {states}; {len(self.parameters)} parameters>"


class ModelMap:
    """A finished map of a model over two of its parameters (or initial
    states), one cell per instance, every row at the cell its indices
    name (as read from its folder by the native reader, which refuses a
    row outside the grid, a cell twice, or axis values not its cell's).

    ``map[name]`` is the 2-D array of a column, rows along ``y`` and
    columns along ``x``; :meth:`to_xarray` and :meth:`to_pandas` give the
    whole map.
    """

    def __init__(self, raw: Dict[str, Any], model: Model, report: Dict[str, Any]):
        import pandas as pd

        columns = {}
        for name, values in raw["columns"]:
            if name in raw["categories"]:
                values = np.array(raw["categories"][name], dtype=object)[values]
            elif values.dtype == np.bool_:
                values = values.astype(np.int64)
            columns[name] = values
        table = pd.DataFrame(columns)
        self._table = table
        #: Each categorical column's full category list, in code order.
        self.categories: Dict[str, List[str]] = {k: list(v) for k, v in raw["categories"].items()}
        #: The colour the regime figure gives each category, as ``#rrggbb``.
        self.colours: Dict[str, List[str]] = {k: list(v) for k, v in raw.get("colours", {}).items()}
        self.model = model
        #: What ran, as run.json's summary has it.
        self.report = report
        names = list(table.columns)
        #: The parameter (or start) along each axis.
        self.x: str = names[0]
        self.y: str = names[1]
        #: (rows, columns): the counts along y and x.
        self.shape: Tuple[int, int] = tuple(raw["shape"])
        self.backend: str = report.get("backend", "")

    @property
    def columns(self) -> List[str]:
        """Every column of the table, in its order."""
        return list(self._table.columns)

    @property
    def observables(self) -> List[str]:
        """The columns after the axes and the cell indices."""
        return self.columns[4:]

    @property
    def x_values(self) -> np.ndarray:
        return self._table[self.x].to_numpy()[: self.shape[1]]

    @property
    def y_values(self) -> np.ndarray:
        return self._table[self.y].to_numpy()[:: self.shape[1]]

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._table.columns:
            raise KeyError(f"{name!r} is not a column of this map (it has {', '.join(self.columns)})")
        return self._table[name].to_numpy().reshape(self.shape)

    def __contains__(self, name: object) -> bool:
        return name in self._table.columns

    def __repr__(self) -> str:
        ny, nx = self.shape
        return (
            f"<slidemap.ModelMap of {self.model.id}: {self.x} x {self.y}, {nx} x {ny} cells, {self.backend}>"
        )

    def _attrs(self) -> Dict[str, Any]:
        return {
            "x": self.x,
            "y": self.y,
            "model": self.model.id,
            "model_name": self.model.name,
            "model_hash": self.model.hash,
            "model_text": self.model.text,
            "regime_minus": self.model.regimes["minus"],
            "regime_plus": self.model.regimes["plus"],
            "regime_sliding": self.model.regimes["sliding"],
            "backend": self.backend,
        }

    def _column_attrs(self, name: str) -> Dict[str, Any]:
        """A column's CF-style ``long_name`` (in the model's symbols and
        words) and ``units`` where the model gives one."""
        states = {s["name"]: s for s in self.model.states}
        params = {p["name"]: p for p in self.model.parameters}
        words = self.model.regimes

        def with_unit(long_name: str, unit: str) -> Dict[str, Any]:
            return {"long_name": long_name, **({"units": unit} if unit else {})}

        if name in params:
            return with_unit(params[name]["symbol"], params[name]["unit"])
        if name.endswith("_0") and name[:-2] in states:
            s = states[name[:-2]]
            return with_unit(f"{s['symbol']}(0)", s["unit"])
        if name.endswith("_end") and name[:-4] in states:
            s = states[name[:-4]]
            return with_unit(f"{s['symbol']} at the end of the window", s["unit"])
        side = {"share_minus": "minus", "share_plus": "plus", "share_sliding": "sliding"}
        if name in side:
            return {"long_name": f"share of the window in {words[side[name]]}", "units": "1"}
        if name.startswith("lyap") and name[4:].isdigit():
            return {"long_name": f"Lyapunov exponent λ{name[4:]}", "units": "1/time"}
        described = {
            "switches": "switches of side in the window",
            "period": "period of the section points (0: none found)",
            "diverged": "whether the state ran away",
            "regime": "the sides the window visited",
        }
        return {"long_name": described.get(name, name)}

    def to_xarray(self):
        """The map as an ``xarray.Dataset``: dimensions named after the
        axes with their values as coordinates, one data variable per
        observable. Every variable and coordinate has the CF attributes
        ``long_name`` (in the model's symbols and words) and ``units``
        where the model gives one. The regime holds codes, with its full
        category list in the CF attributes ``flag_values`` and
        ``flag_meanings`` (and ``categories``, the names as they are, and
        ``flag_colors``, the regime figure's colours, so that
        ``ds["regime"].slidemap.plot()`` draws the named classes); the
        model's name, hash and text are in ``attrs``."""
        return self._dataset(self._values, self.x_values, self.y_values)

    def _values(self, name: str) -> np.ndarray:
        """Observable ``name`` as the Dataset holds it: the regime's codes
        into its categories as int16, any other as its column."""
        if name in self.categories:
            codes = {c: k for k, c in enumerate(self.categories[name])}
            return np.vectorize(codes.__getitem__, otypes=[np.int16])(self[name])
        return self[name]

    def _dtype(self, name: str) -> np.dtype:
        """The type of observable ``name``'s values in the Dataset."""
        return np.dtype(np.int16) if name in self.categories else self._table[name].dtype

    def _dataset(self, values, x_values: np.ndarray, y_values: np.ndarray):
        """The Dataset of :meth:`to_xarray`, each observable's 2-D values
        from ``values(name)`` (numpy, or dask for a lazy map)."""
        import xarray as xr

        from . import _plot  # noqa: F401  (the .slidemap accessor)

        dims = (self.y, self.x)
        data = {}
        for name in self.observables:
            attrs = self._column_attrs(name)
            if name in self.categories:
                cats = self.categories[name]
                attrs.update(
                    flag_values=np.arange(len(cats), dtype=np.int16),
                    # CF's flag_meanings are words without blanks.
                    flag_meanings=" ".join(c.replace(" ", "_") for c in cats),
                    categories=list(cats),
                )
                if name in self.colours:
                    attrs["flag_colors"] = " ".join(self.colours[name])
            data[name] = (dims, values(name), attrs)
        coords = {
            axis: (axis, values.copy(), self._column_attrs(axis))
            for axis, values in ((self.x, x_values), (self.y, y_values))
        }
        return xr.Dataset(data, coords=coords, attrs=self._attrs())

    def to_pandas(self):
        """The map's table as a ``pandas.DataFrame``, with the attributes of
        :meth:`to_xarray` in ``attrs``."""
        df = self._table.copy()
        df.attrs.update(self._attrs())
        return df
