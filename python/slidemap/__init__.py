"""slidemap from Python: dense sliding-bifurcation maps of a Filippov
relative rotation system with backlash and dry friction.

Each function runs one of the library's studies, the same code the
``slidemap`` command line runs, with the GIL released; Ctrl-C stops it
within a second and leaves nothing half-written. ::

    import slidemap
    m = slidemap.sweep()                    # the paper's map, 256 x 256
    ds = m.to_xarray()                      # dims (f0, fs), one variable per observable
    t = slidemap.trace(set={"fs": 2.5})     # one reference run
    t.samples, t.events, t.summary
"""

from __future__ import annotations

import contextlib
import html
import json
import math
import numbers
import os
import sys
import tempfile
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

from . import _slidemap
from ._map import Map
from ._model import Model, ModelMap
from ._progress import ProgressArg, is_bool, watcher
from .errors import BackendError, DataError, Error, IntegrationError, SettingError

__all__ = [
    "sweep",
    "open_map",
    "trace",
    "bifurcation",
    "boundary",
    "validate",
    "devices",
    "explore",
    "Explorer",
    "Map",
    "Model",
    "ModelMap",
    "Trace",
    "Error",
    "SettingError",
    "BackendError",
    "IntegrationError",
    "DataError",
    "__version__",
]

__version__: str = _slidemap.version()

#: The defaults the keywords share with the command line's flags, from the
#: library's one table of them.
_D: Dict[str, Any] = _slidemap.defaults()

#: An axis: the command line's ``NAME=START:END:COUNT`` text, or
#: ``(name, start, end, count)``.
AxisArg = Union[str, Tuple[str, float, float, int]]


def _shown(value: Any) -> str:
    """A value as a message shows it: a huge integer in scientific notation."""
    if isinstance(value, numbers.Integral) and abs(int(value)) >= 10**16:
        return (
            f"{float(value):.4g}"
            if abs(int(value)) < 10**308
            else f"an integer of {len(str(abs(int(value))))} digits"
        )
    return repr(value)


def _scalar(value: Any) -> Any:
    """A numpy scalar or 0-d array as the Python number it holds; anything else as it is."""
    if getattr(value, "ndim", None) == 0 and hasattr(value, "item"):
        return value.item()
    return value


def _number(keyword: str, value: Any) -> float:
    """Any real number (Python's, numpy's scalars and 0-d arrays) as a float."""
    plain = _scalar(value)
    if is_bool(value):
        raise SettingError(f"{keyword} {_shown(plain)} must be a number, not a boolean")
    if not isinstance(plain, numbers.Real):
        raise SettingError(f"{keyword} {_shown(plain)} must be a number")
    try:
        return float(plain)
    except OverflowError:
        raise SettingError(f"{keyword} {_shown(plain)} is beyond the largest float (about 1.8e308)") from None


def _count(keyword: str, value: Any, low: int = 0, high: int = 2**63 - 1) -> int:
    """Any whole number (Python's, numpy's integer scalars and 0-d arrays) from ``low`` to ``high``."""
    plain = _scalar(value)
    if is_bool(value):
        raise SettingError(f"{keyword} {_shown(plain)} must be an integer, not a boolean")
    if not isinstance(plain, numbers.Integral):
        raise SettingError(f"{keyword} {_shown(plain)} must be an integer")
    plain = int(plain)
    if not low <= plain <= high:
        raise SettingError(f"{keyword} {_shown(plain)} must be an integer from {low} to {high}")
    return plain


def _flag(keyword: str, value: Any) -> bool:
    """True or False (Python's or numpy's); nothing else, not even "no"."""
    if is_bool(value) and getattr(value, "ndim", 0) == 0:
        return bool(value)
    raise SettingError(f"{keyword} {_shown(_scalar(value))} must be True or False")


def _settings(set: Optional[Mapping[str, float]]) -> List[Tuple[str, float]]:
    if set is None:
        return []
    if not isinstance(set, Mapping):
        raise SettingError(f"set {set!r} must be a dict of parameter values, like {{'fs': 2.5}}")
    out = []
    for name, value in set.items():
        if not isinstance(name, str):
            raise SettingError(f"set key {name!r} must be a parameter's name")
        out.append((name, _number(f"set['{name}']", value)))
    return out


def _state(x0: Sequence[float]) -> Tuple[float, float, float]:
    try:
        values = tuple(x0)
    except TypeError:
        values = ()
    if len(values) != 3:
        raise SettingError(f"x0 {x0!r} must be three numbers (x1, x2, x3)")
    return tuple(_number(f"x0[{i}]", v) for i, v in enumerate(values))  # type: ignore[return-value]


def _axis(keyword: str, value: Any) -> AxisArg:
    if isinstance(value, str):
        return value
    if isinstance(value, (tuple, list)) and len(value) == 4:
        name, start, end, count = value
        if not isinstance(name, str):
            raise SettingError(f"{keyword} name {name!r} must be a parameter's name")
        return (
            name,
            _number(f"{keyword} start", start),
            _number(f"{keyword} end", end),
            _count(f"{keyword} count", count, 1),
        )
    raise SettingError(f"{keyword} {value!r} must be 'NAME=START:END:COUNT' or (name, start, end, count)")


def _common(
    backend,
    precision,
    transient,
    window,
    steps_per_period,
    set,
    lyapunov,
    x0,
    backlash="cubic",
    event_cap=8,
    rtol=1e-10,
    atol=1e-12,
) -> Dict[str, Any]:
    """The keywords every ensemble study takes, checked, as the native module takes them."""
    return dict(
        backlash=str(backlash),
        event_cap=_count("event_cap", event_cap, 1, 2**32 - 1),
        rtol=_number("rtol", rtol),
        atol=_number("atol", atol),
        backend=str(backend),
        precision=str(precision),
        transient=_number("transient", transient),
        window=_number("window", window),
        steps_per_period=_count("steps_per_period", steps_per_period, 0, 2**32 - 1),
        set=_settings(set),
        lyapunov=_flag("lyapunov", lyapunov),
        x0=_state(x0),
    )


@contextmanager
def _watched(progress: ProgressArg) -> Iterator[Any]:
    call, close = watcher(progress)
    try:
        yield call
    finally:
        close()


#: How run.json writes the floats JSON has no number for.
_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _floats(value: Any, key: str = "") -> Any:
    """A report with the texts run.json writes for non-finite floats
    ("-inf" for a direction a sliding entry removed) as floats, and a
    spectrum's nulls (JSON's -inf) as -inf."""
    if isinstance(value, dict):
        return {k: _floats(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [-math.inf if v is None and key == "exponents" else _floats(v, key) for v in value]
    if isinstance(value, str) and value in _NON_FINITE:
        return _NON_FINITE[value]
    return value


def _study(native, tables: Sequence[str], out, progress, *args) -> Tuple[Dict[str, Any], List[Any]]:
    """Runs ``native(*args, out=folder, progress=...)``, a study that writes
    into a folder: ``out`` (kept) or a temporary one, removed afterwards.
    Gives back its report and its ``tables`` as DataFrames."""
    import pandas as pd

    with contextlib.ExitStack() as stack:
        if out is None:
            folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="slidemap-"))) / "out"
        else:
            folder = Path(out)
        call = stack.enter_context(_watched(progress))
        report = _floats(json.loads(native(*args, out=folder, progress=call)))
        frames = [pd.read_csv(folder / table) for table in tables]
        if out is None:
            report.pop("out", None)
        else:
            report["files"] = sorted(p.name for p in folder.iterdir())
    return report, frames


def sweep(
    x: Optional[AxisArg] = None,
    y: Optional[AxisArg] = None,
    *,
    backend: str = _D["backend"],
    precision: str = _D["precision"],
    transient: float = _D["transient"],
    window: float = _D["window"],
    steps_per_period: int = _D["steps_per_period"],
    set: Optional[Mapping[str, float]] = None,
    lyapunov: bool = False,
    x0: Optional[Sequence[float]] = None,
    backlash: str = _D["backlash"],
    event_cap: int = _D["event_cap"],
    attractor_tol: Optional[float] = None,
    attractors: Optional[int] = None,
    model: Optional[Model] = None,
    dt: float = _D["dt"],
    period_max: Optional[int] = None,
    out: Union[str, Path, None] = None,
    progress: ProgressArg = True,
) -> Union[Map, ModelMap]:
    """A two-parameter map, computed in memory (``slidemap sweep``).

    ``x`` and ``y`` are axes over two parameters (or x1_0, x2_0, x3_0 for a
    basin map), as ``"fs=0:3:256"`` or ``("fs", 0.0, 3.0, 256)``; the
    paper's plane by default. ``set`` sets other parameters,
    ``{"f1": 1.5}``. ``backend`` is ``"auto"`` (a hardware GPU if there is
    one, else the CPU), ``"cpu"`` or ``"gpu"``; ``precision`` ``"f32"`` or
    ``"f64"``. ``lyapunov`` also computes the Lyapunov spectrum and the
    dynamics class. ``backlash`` is the paper's law (``"cubic"`` or
    ``"deadzone"``), ``event_cap`` the most events a step resolves, and
    ``attractor_tol``/``attractors`` label a basin map's attractors, as the
    command line's flags of those names do. ``progress`` is True (a tqdm
    bar where tqdm is installed), False, or a callable of ``(stage, done,
    total)``.

    With ``model`` (a :class:`Model`), the map is of your own system: ``x``
    and ``y`` (required) sweep two of its parameters or starts (``x1_0``),
    ``set`` its parameters, ``x0`` its start, ``dt`` an autonomous model's
    step, ``period_max`` the longest period looked for; it runs on the CPU
    ensemble (``backend="gpu"``: on wgpu) into ``out`` (kept) or a
    temporary folder, and gives a :class:`ModelMap`.

    The map's numbers equal those of ``slidemap sweep`` with the same
    settings, cell for cell. Raises :class:`SettingError` for a bad value
    and :class:`BackendError` where the backend cannot run.
    """
    if model is not None:
        model = _model_of(model)
        law = _law(backlash, model)
        if _run_time(model, period_max=period_max):
            x, y = _model_plane(model, x, y)
            common = _model_common(
                backend,
                precision,
                transient,
                window,
                steps_per_period,
                set,
                lyapunov,
                x0,
                period_max,
                event_cap,
            )
            with contextlib.ExitStack() as stack:
                if out is None:
                    folder = (
                        Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="slidemap-"))) / "out"
                    )
                else:
                    folder = Path(out)
                call = stack.enter_context(_watched(progress))
                native = _slidemap.model_sweep(
                    model._native, x, y, common, _number("dt", dt), out=folder, progress=call
                )
                return ModelMap(_slidemap.open_model_map(folder), model, json.loads(native))
        backlash = law
    if out is not None:
        raise SettingError(
            "out keeps a model's map folder; the paper's map is computed in memory "
            "(slidemap.sweep(...).to_xarray()), and so is that of its model files, which run compiled "
            "(give period_max to run one on the run-time path)"
        )
    x = "fs=0:3:256" if x is None else x
    y = "f0=2:5:256" if y is None else y
    common = _common(
        backend,
        precision,
        transient,
        window,
        steps_per_period,
        set,
        lyapunov,
        (0.0, 0.0, 0.0) if x0 is None else x0,
        backlash,
        event_cap,
    )
    x, y = _axis("x", x), _axis("y", y)
    tol = None if attractor_tol is None else _number("attractor_tol", attractor_tol)
    most = None if attractors is None else _count("attractors", attractors, 1, 8)
    with _watched(progress) as call:
        raw = _slidemap.sweep(x, y, common, tol, most, progress=call)
    return Map(raw)


def _law(backlash: Any, model: Optional[Model]) -> str:
    """The paper's backlash law a study runs: ``backlash``, or a paper
    model file's own (a model file writes its law; ``backlash`` beside one
    is refused, as the command line refuses it)."""
    if model is None:
        return str(backlash)
    if backlash != "cubic":
        raise SettingError(
            f"backlash {backlash!r} chooses the paper's backlash law; a model file writes its own "
            "(the dead zone ships as slidemap.Model('relative_rotation_deadzone'))"
        )
    return model.compiled


def _model_of(model: Any) -> Model:
    if not isinstance(model, Model):
        raise SettingError(f"model {model!r} must be a slidemap.Model (slidemap.Model('file.toml'))")
    return model


def _model_plane(model: Model, x, y) -> Tuple[Any, Any]:
    """A model map's two axes, checked: both are needed."""
    if x is None or y is None:
        names = ", ".join(p["name"] for p in model.parameters)
        raise SettingError(f"a model's map needs x and y, over two of its parameters ({names}) or starts")
    return _axis("x", x), _axis("y", y)


def _model_common(
    backend, precision, transient, window, steps_per_period, set, lyapunov, x0, period_max, event_cap=8
) -> Dict[str, Any]:
    """The keywords a model's map takes, checked, as the native module takes them."""
    return dict(
        backend=str(backend),
        precision=str(precision),
        transient=_number("transient", transient),
        window=_number("window", window),
        steps_per_period=_count("steps_per_period", steps_per_period, 0, 2**32 - 1),
        set=_settings(set),
        x0=_start(x0),
        period_max=_count("period_max", 16 if period_max is None else period_max, 1, 1024),
        lyapunov=_flag("lyapunov", lyapunov),
        event_cap=_count("event_cap", event_cap, 1, 2**32 - 1),
    )


def _model_line(transient, window, set, x0) -> Dict[str, Any]:
    """The keywords a model's one-parameter study takes, checked."""
    return dict(
        set=_settings(set),
        x0=_start(x0),
        transient=_number("transient", transient),
        window=_number("window", window),
    )


def _window_start(transient: float, end: float) -> float:
    """Where a model trace's window starts: at the transient, or at 0 for
    a run that ends before it."""
    return transient if transient < end else 0.0


def _run_time(model: Model, period_max: Optional[int] = None) -> bool:
    """Whether ``model`` runs on the run-time path: any model but the
    paper's two files unchanged, which run compiled on the built-in engine
    (as the command line runs them), unless a setting only the run-time
    path has (``period_max``) is given."""
    return model.compiled is None or period_max is not None


def _start(x0: Optional[Sequence[float]]) -> Optional[List[float]]:
    if x0 is None:
        return None
    try:
        values = list(x0)
    except TypeError:
        raise SettingError(f"x0 {x0!r} must be a sequence of numbers, one a state") from None
    return [_number(f"x0[{i}]", v) for i, v in enumerate(values)]


def open_map(path: Union[str, Path], chunks=None):
    """The map of a folder written by ``slidemap sweep`` or ``slidemap
    merge`` (its ``map.parquet``), checked as the command line checks it;
    a :class:`ModelMap` for a folder of ``slidemap sweep --model`` (or of
    ``slidemap merge`` of its shards), its model the text kept in its
    run.json.

    With ``chunks`` (a number of rows along y, ``"auto"`` for about 2**20
    cells a chunk, or ``{y: rows}``), the map opens lazily, as the
    ``xarray.Dataset`` of ``to_xarray()`` whose variables are dask arrays:
    only the configuration and the table's footer are read now, and each
    chunk's rows when a computation needs them (each checked to be of the
    cells its place in the table says), so a map larger than memory can
    be reduced (``ds.duty.mean()``) or sliced (``ds.sel(...)``). It needs
    dask and pyarrow (``pip install 'slidemap[lazy]'``)."""
    path = Path(path)
    try:
        command = json.loads((path / "run.json").read_text()).get("command")
    except (OSError, ValueError, AttributeError):
        command = None
    model = command in ("model-sweep", "model-merge")
    if chunks is not None:
        from ._lazy import open_dataset

        if model:
            raw = _slidemap.open_model_map_layout(path)
            m = ModelMap(raw, Model(raw["text"], name=raw["id"]), {"backend": raw["backend"]})
        else:
            raw = _slidemap.open_map_layout(path)
            m = Map(raw)
        return open_dataset(path / "map.parquet", chunks, m, raw["x_values"], raw["y_values"])
    if model:
        raw = _slidemap.open_model_map(path)
        model = Model(raw["text"], name=raw["id"])
        return ModelMap(raw, model, {"backend": raw["backend"], "seconds": raw["seconds"]})
    return Map(_slidemap.open_map(path))


class Trace:
    """One run of the reference integrator (``slidemap trace``)."""

    def __init__(self, samples, events, summary: Dict[str, Any]):
        #: The sampled time history: t, x1, x2, x3, mode, K1, K2.
        self.samples = samples
        #: Every event: t, kind, from, to, x1, x2, x3, K1, K2.
        self.events = events
        #: The observables of the window and the run's cost, as run.json has them.
        self.summary = summary

    def __repr__(self) -> str:
        s, n, e = self.summary, len(self.samples), len(self.events)
        return f"<slidemap.Trace {s.get('regime')}, duty {s.get('duty')}, {n} samples, {e} events>"


def trace(
    *,
    set: Optional[Mapping[str, float]] = None,
    transient: float = _D["transient"],
    window: float = _D["window"],
    t_end: Optional[float] = None,
    dt_out: float = _D["dt_out"],
    lyapunov: bool = False,
    x0: Optional[Sequence[float]] = None,
    backlash: str = _D["backlash"],
    rtol: float = _D["rtol"],
    atol: float = _D["atol"],
    periods: int = _D["periods"],
    model: Optional[Model] = None,
    out: Union[str, Path, None] = None,
    progress: ProgressArg = True,
) -> Trace:
    """One instance by the event-located reference integrator
    (``slidemap trace``): its samples every ``dt_out`` up to ``t_end``
    (default transient + window), its events and its observables. With
    ``out`` the command line's files (trace.csv, events.csv, trace.png,
    run.json) are kept in that folder. With ``model`` (a :class:`Model`),
    the run is of your own system: its samples (t, its states, the side)
    and its switches between sides, its share of the window (from
    ``transient`` on, or the whole run if it ends sooner) on each side (``summary["shares"]``), and with
    ``lyapunov`` its spectrum (``summary["exponents"]``, one a state),
    measured over the window too. The paper's model files run
    as without ``model``, on the built-in engine. ``rtol`` and ``atol`` are
    the reference's tolerances, ``periods`` the periods trace.png shows,
    and ``backlash`` the paper's law, as the command line's flags."""
    if model is not None and not _run_time(_model_of(model)):
        backlash = _law(backlash, model)
    elif model is not None:
        _law(backlash, model)
        model = _model_of(model)
        end = (
            _number("transient", transient) + _number("window", window)
            if t_end is None
            else _number("t_end", t_end)
        )
        summary, (samples, events) = _study(
            _slidemap.model_trace,
            ["trace.csv", "switches.csv"],
            out,
            progress,
            model._native,
            _settings(set),
            end,
            _window_start(_number("transient", transient), end),
            _number("dt_out", dt_out),
            _start(x0),
            _flag("lyapunov", lyapunov),
            (_number("rtol", rtol), _number("atol", atol)),
        )
        return Trace(samples, events, summary)
    # The reference integrator takes no backend, precision or steps.
    x0 = (0.0, 0.0, 0.0) if x0 is None else x0
    common = _common("cpu", "f64", transient, window, 64, set, lyapunov, x0, backlash, 8, rtol, atol)
    t_end = None if t_end is None else _number("t_end", t_end)
    tables = ["trace.csv", "events.csv"]
    shown = _count("periods", periods, 1, 2**32 - 1)
    summary, (samples, events) = _study(
        _slidemap.trace, tables, out, progress, common, t_end, _number("dt_out", dt_out), shown
    )
    return Trace(samples, events, summary)


def bifurcation(
    param: AxisArg = _D["param"],
    *,
    ics: int = _D["ics"],
    var: str = _D["var"],
    section: str = _D["section"],
    backlash: str = _D["backlash"],
    event_cap: int = _D["event_cap"],
    backend: str = _D["backend"],
    precision: str = _D["precision"],
    transient: float = _D["transient"],
    window: float = _D["window"],
    steps_per_period: int = _D["steps_per_period"],
    set: Optional[Mapping[str, float]] = None,
    lyapunov: bool = False,
    x0: Optional[Sequence[float]] = None,
    model: Optional[Model] = None,
    out: Union[str, Path, None] = None,
    progress: ProgressArg = True,
):
    """A one-parameter bifurcation diagram (``slidemap bifurcation``): the
    rows of bifurcation.csv as a ``pandas.DataFrame``, the run's summary in
    its ``attrs["summary"]``; ``ics`` initial states per value, ``var``
    the state of the stroboscopic panel and ``section`` that of the Σ
    panel. With ``out`` the command line's files are kept in that folder.

    With ``model`` (a :class:`Model`), the diagram is of your own system,
    by its reference integrator: each state at the stroboscopic (or
    section) points along ``param``, one of its parameters; ``x0`` is its
    start (the model's by default), and ``ics``, ``lyapunov`` and the
    ensemble's settings do not apply."""
    law = _law(backlash, None if model is None else _model_of(model))
    if model is not None and _run_time(model):
        for name, given in (
            ("ics", ics != 1),
            ("lyapunov", lyapunov),
            ("var/section", (var, section) != ("x1", "x1")),
        ):
            if given:
                raise SettingError(f"{name} is not available with a model's bifurcation diagram yet")
        table_name = "bifurcation.csv"
        summary, (table,) = _study(
            _slidemap.model_bifurcation,
            [table_name],
            out,
            progress,
            model._native,
            _axis("param", param),
            _model_line(transient, window, set, x0),
        )
        table.attrs["summary"] = summary
        return table
    x0 = (0.0, 0.0, 0.0) if x0 is None else x0
    common = _common(
        backend, precision, transient, window, steps_per_period, set, lyapunov, x0, law, event_cap
    )
    summary, (table,) = _study(
        _slidemap.bifurcation,
        ["bifurcation.csv"],
        out,
        progress,
        _axis("param", param),
        _count("ics", ics, 1, 2**32 - 1),
        (str(var), str(section)),
        common,
    )
    table.attrs["summary"] = summary
    return table


def boundary(
    param: AxisArg = f"fs=0:3:{_D['points']}",
    *,
    y: Optional[AxisArg] = None,
    tol: Optional[float] = None,
    backend: str = _D["backend"],
    precision: str = _D["precision"],
    transient: float = _D["transient"],
    window: float = _D["window"],
    steps_per_period: int = _D["steps_per_period"],
    set: Optional[Mapping[str, float]] = None,
    x0: Optional[Sequence[float]] = None,
    backlash: str = _D["backlash"],
    event_cap: int = _D["event_cap"],
    rtol: float = _D["rtol"],
    reference: str = _D["reference"],
    model: Optional[Model] = None,
    out: Union[str, Path, None] = None,
    progress: ProgressArg = True,
):
    """Regime boundaries along ``param``, or on the ``param`` by ``y`` map
    (``slidemap boundary``), each bracketed by the ensemble and confirmed
    by the reference integrator: the rows of boundary.csv as a
    ``pandas.DataFrame``, the run's summary in its ``attrs["summary"]``.
    With ``out`` the command line's files are kept in that folder.
    ``rtol`` and ``reference`` (``"taylor"`` or ``"dopri5"``) choose the
    reference integrator, as the command line's flags do.

    With ``model`` (a :class:`Model`), the boundaries are your own
    system's, along ``param`` (one of its parameters, NAME=START:END:COUNT):
    its reference at each value, then each change of regime (the sides
    its window visits) bisected to ``tol`` (default 1e-6); with ``y`` over
    the map of two parameters, every row searched along ``param`` and
    every column along ``y``."""
    law = _law(backlash, None if model is None else _model_of(model))
    if model is not None and _run_time(model):
        summary, (table,) = _study(
            _slidemap.model_boundary,
            ["boundary.csv"],
            out,
            progress,
            model._native,
            _axis("param", param),
            None if y is None else _axis("y", y),
            _model_line(transient, window, set, x0),
            1e-6 if tol is None else _number("tol", tol),
        )
        table.attrs["summary"] = summary
        return table
    x0 = (0.0, 0.0, 0.0) if x0 is None else x0
    common = _common(
        backend, precision, transient, window, steps_per_period, set, False, x0, law, event_cap, rtol
    )
    param = _axis("param", param)
    y = None if y is None else _axis("y", y)
    tol = None if tol is None else _number("tol", tol)
    summary, (table,) = _study(
        _slidemap.boundary, ["boundary.csv"], out, progress, param, y, tol, str(reference), common
    )
    table.attrs["summary"] = summary
    return table


def validate(
    x: Optional[AxisArg] = None,
    y: Optional[AxisArg] = None,
    *,
    paper_points: bool = True,
    cpu_only: bool = False,
    transient: float = _D["transient"],
    window: float = _D["window"],
    steps_per_period: int = _D["steps_per_period"],
    set: Optional[Mapping[str, float]] = None,
    x0: Optional[Sequence[float]] = None,
    backlash: str = _D["backlash"],
    event_cap: int = _D["event_cap"],
    rtol: float = _D["rtol"],
    model: Optional[Model] = None,
    dt: float = _D["dt"],
    period_max: Optional[int] = None,
    out: Union[str, Path, None] = None,
    progress: ProgressArg = True,
) -> Dict[str, Any]:
    """Every ensemble backend against the reference integrator on a grid
    (``slidemap validate``; by default fs=0:3:12 by f0=2:5:12): the report
    as a dict (``passed``, ``comparisons``, ``tolerances``, ``failures``),
    with the rows of validate.csv as a ``pandas.DataFrame`` under
    ``"table"``. With ``out`` the command line's files are kept in that
    folder.

    With ``model`` (a :class:`Model`), the check is of your own system: the
    CPU ensemble in f32 and f64 against its reference (to ``rtol``) on the
    ``x`` by ``y`` grid (required), with the instances.csv rows under
    ``"table"``; ``paper_points`` and ``cpu_only`` do not apply. ``rtol``
    is the reference's tolerance."""
    law = _law(backlash, None if model is None else _model_of(model))
    if model is not None and _run_time(model, period_max=period_max):
        x, y = _model_plane(model, x, y)
        common = _model_common(
            "cpu", "f64", transient, window, steps_per_period, set, False, x0, period_max, event_cap
        )
        report, (table,) = _study(
            _slidemap.model_validate,
            ["instances.csv"],
            out,
            progress,
            model._native,
            x,
            y,
            common,
            _number("dt", dt),
            _number("rtol", rtol),
        )
        report["table"] = table
        return report
    x0 = (0.0, 0.0, 0.0) if x0 is None else x0
    common = _common("auto", "f32", transient, window, steps_per_period, set, False, x0, law, event_cap, rtol)
    x = "fs=0:3:12" if x is None else x
    y = "f0=2:5:12" if y is None else y
    x, y = _axis("x", x), _axis("y", y)
    report, (table,) = _study(
        _slidemap.validate,
        ["validate.csv"],
        out,
        progress,
        x,
        y,
        _flag("paper_points", paper_points),
        _flag("cpu_only", cpu_only),
        common,
    )
    report["table"] = table
    return report


def devices() -> List[Dict[str, Any]]:
    """The GPU adapters wgpu sees (``slidemap devices``): index, name,
    backend, type, driver and f64 support of each."""
    return json.loads(_slidemap.devices())


class Explorer:
    """A map on a local web page (``slidemap explore``), served by this
    process until :meth:`stop` (or the end of a ``with`` block). Open
    :attr:`url` in a browser; in a notebook the object shows the page
    inline."""

    def __init__(self, served: Any, base_url: Optional[str] = None):
        self._served = served
        self._base_url = base_url

    @property
    def url(self) -> str:
        """The page's address, with its token: keep it to yourself."""
        return self._served.url

    @property
    def page_url(self) -> str:
        """Where a browser reaches the page from a notebook: ``base_url``
        if one was given; on a JupyterHub (``JUPYTERHUB_SERVICE_PREFIX``
        set) its jupyter-server-proxy address, PREFIX/proxy/PORT/; else
        :attr:`url`. Always with the token."""
        token = self.url.split("?token=", 1)[1]
        base = self._base_url
        prefix = os.environ.get("JUPYTERHUB_SERVICE_PREFIX")
        if base is None and prefix:
            port = self.url.split("://", 1)[1].split("/", 1)[0].rsplit(":", 1)[1]
            base = f"{prefix.rstrip('/')}/proxy/{port}/"
        if base is None:
            return self.url
        return f"{base.rstrip('/')}/?token={token}"

    @property
    def running(self) -> bool:
        """Whether the server still answers."""
        return self._served.running

    def stop(self) -> None:
        """Stops the server (a zoom it runs is cancelled with it)."""
        self._served.stop()

    def __enter__(self) -> "Explorer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def __repr__(self) -> str:
        state = "serving" if self.running else "stopped"
        return f"<slidemap.Explorer {state} {self.url}>"

    def _repr_html_(self) -> str:
        src = html.escape(self.page_url, quote=True)
        local = html.escape(self.url)
        hint = (
            f"<p>The page is served at {local}. If it stays blank here, the notebook runs on another "
            "machine: on a JupyterHub with jupyter-server-proxy it is shown through PREFIX/proxy/PORT/, "
            "and elsewhere <code>slidemap.explore(..., base_url=...)</code> names the address your "
            "browser reaches it at (an ssh tunnel: <code>ssh -L PORT:127.0.0.1:PORT host</code>).</p>"
        )
        return f'<iframe src="{src}" width="100%" height="900" style="border: 0"></iframe>{hint}'


def explore(
    path: Union[str, Path, None] = None,
    *,
    boundary: Union[str, Path, None] = None,
    host: str = _D["host"],
    port: Optional[int] = None,
    backend: str = _D["backend"],
    precision: str = _D["precision"],
    base_url: Optional[str] = None,
    progress: ProgressArg = True,
) -> Explorer:
    """Serves a map folder written by ``slidemap sweep`` or ``merge`` (a
    model's map included, such as a ``sweep(model=..., out=...)`` folder)
    on a local web page, as ``slidemap explore`` does: hover for a cell's
    values, click for its reference trace, drag a rectangle to sweep it
    again. Without ``path`` the paper's map is computed first (on
    ``backend`` in ``precision``). ``boundary`` draws a ``boundary``
    result's points over the maps; ``port`` None takes the first free of
    8750 to 8759, 0 any free one. Every request must carry the token in
    :attr:`Explorer.url`. In a notebook on another machine (a JupyterHub)
    the page is shown at :attr:`Explorer.page_url`: through
    jupyter-server-proxy where ``JUPYTERHUB_SERVICE_PREFIX`` is set, or
    at ``base_url``, the address (without the token) at which your
    browser reaches the server, such as a proxy's or a tunnel's."""
    if port is not None:
        port = _count("port", port, 0, 65535)
    path = None if path is None else Path(path)
    boundary = None if boundary is None else Path(boundary)
    with _watched(progress) as call:
        served = _slidemap.explore(
            path, boundary, str(host), port, str(backend), str(precision), progress=call
        )
    if served.exposure:
        # As the command line warns of it: the page serves every network.
        message = f"slidemap: {served.exposure}"
        warnings.warn(message, UserWarning, stacklevel=2)
        print(message, file=sys.stderr)
    return Explorer(served, None if base_url is None else str(base_url))
