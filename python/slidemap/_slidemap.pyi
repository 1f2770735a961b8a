"""Type stubs of the native module. Use the functions of :mod:`slidemap`,
which check their arguments and make maps, Datasets and DataFrames of
what these give back."""

from pathlib import Path
from typing import Any, Callable, Dict, Optional, Tuple, Union

Axis = Union[str, Tuple[str, float, float, int]]
Watcher = Optional[Callable[[str, int, int], None]]

class RawMap(Dict[str, Any]):
    """``columns``: [(name, 1-D array)] in table order (a categorical one
    as uint16 codes); ``categories``: {name: [category]}; ``metadata``:
    {key: value}; ``shape``: (ny, nx); ``axes``: (x, y); ``attrs``:
    {name: {long_name, units}}; ``backend``, ``device``, ``seconds``."""

class Common(Dict[str, Any]):
    """The keywords every ensemble study takes: ``backend``,
    ``precision``, ``transient``, ``window``, ``steps_per_period``,
    ``set`` ([(name, value)]), ``lyapunov``, ``x0`` and ``backlash``."""

def sweep(
    x: Axis,
    y: Axis,
    common: Common,
    attractor_tol: Optional[float] = None,
    attractors: Optional[int] = None,
    progress: Watcher = None,
) -> RawMap:
    """A 2-D sweep in memory."""

def open_map(path: Path) -> RawMap:
    """The finished map of a sweep's or merge's folder."""

def open_map_layout(path: Path) -> Dict[str, Any]:
    """A sweep's or merge's map as ``open_map`` gives it, its columns without a row, and
    ``x_values`` and ``y_values``."""

def trace(
    common: Common, t_end: Optional[float], dt_out: float, periods: int, out: Path, progress: Watcher = None
) -> str:
    """One reference run into folder ``out``; the report as JSON."""

def bifurcation(
    param: Axis, ics: int, panels: Tuple[str, str], common: Common, out: Path, progress: Watcher = None
) -> str:
    """A bifurcation diagram into folder ``out``; the report as JSON."""

def boundary(
    param: Axis,
    y: Optional[Axis],
    tol: Optional[float],
    reference: str,
    common: Common,
    out: Path,
    progress: Watcher = None,
) -> str:
    """A boundary search into folder ``out``; the report as JSON."""

def validate(
    x: Axis, y: Axis, paper_points: bool, cpu_only: bool, common: Common, out: Path, progress: Watcher = None
) -> str:
    """A validation into folder ``out``; the report as JSON."""

class NativeModel:
    """A model file, read and checked."""

    @staticmethod
    def parse(text: str, name: str) -> "NativeModel": ...
    @staticmethod
    def read(path: Path) -> "NativeModel": ...
    @staticmethod
    def shipped(name: str) -> Optional["NativeModel"]: ...
    def describe(self) -> str: ...

def model_sweep(
    model: NativeModel,
    x: Axis,
    y: Axis,
    common: Dict[str, Any],
    dt: float,
    out: Path,
    progress: Watcher = None,
) -> str:
    """A model's map into folder ``out``; the report as JSON."""

def model_trace(
    model: NativeModel,
    set: Any,
    t_end: float,
    t_window: float,
    dt_out: float,
    x0: Optional[Any],
    lyapunov: bool,
    tolerances: Tuple[float, float],
    out: Path,
    progress: Watcher = None,
) -> str:
    """A model's reference run into folder ``out``; the report as JSON."""

def model_validate(
    model: NativeModel,
    x: Axis,
    y: Axis,
    common: Dict[str, Any],
    dt: float,
    rtol: float,
    out: Path,
    progress: Watcher = None,
) -> str:
    """A model's ensembles against its reference into folder ``out``; the report as JSON."""

def model_bifurcation(
    model: NativeModel,
    param: Axis,
    line: Dict[str, Any],
    out: Path,
    progress: Watcher = None,
) -> str:
    """A model's bifurcation diagram into folder ``out``; the report as JSON."""

def model_boundary(
    model: NativeModel,
    param: Axis,
    y: Optional[Axis],
    line: Dict[str, Any],
    tol: float,
    out: Path,
    progress: Watcher = None,
) -> str:
    """A model's changes of regime along one parameter into folder ``out``; the report as JSON."""

def open_model_map(path: Path) -> Dict[str, Any]:
    """A model map folder's placed columns, its model's text, and how it ran."""

def open_model_map_layout(path: Path) -> Dict[str, Any]:
    """A model map as ``open_model_map`` gives it, its columns without a row, and
    ``x_values`` and ``y_values``."""

def devices() -> str:
    """The GPU adapters wgpu sees, as JSON."""

class Served:
    """A served explore page: ``url``, ``running`` and ``stop()``."""

    url: str
    exposure: Optional[str]
    running: bool
    def stop(self) -> None: ...

def explore(
    path: Optional[Path],
    boundary: Optional[Path],
    host: str,
    port: Optional[int],
    backend: str,
    precision: str,
    progress: Watcher = None,
) -> Served:
    """Serves a map folder (or the paper's map, computed first) on a local web page."""

def defaults() -> Dict[str, Any]:
    """The defaults the command line's flags and the keywords share, by keyword."""

def version() -> str:
    """The library's version."""
