"""Progress of a long run: a tqdm bar where tqdm is installed, nothing
otherwise, or a callable of the user's."""

from __future__ import annotations

from typing import Callable, Optional, Tuple, Union

Watcher = Callable[[str, int, int], None]
ProgressArg = Union[bool, Watcher, None]

#: What each stage counts, for the bar's unit.
_UNITS = {"sweep": "steps", "reading tiles": "cells"}


def is_bool(value: object) -> bool:
    """Whether ``value`` is a boolean: Python's, numpy's, or a numpy array of them."""
    return (
        isinstance(value, bool)
        or type(value).__name__ == "bool_"
        or getattr(getattr(value, "dtype", None), "kind", None) == "b"
    )


def _tqdm():
    """tqdm's notebook bar where ipywidgets can draw it, its text bar
    elsewhere (tqdm.auto without ipywidgets warns "IProgress not found"
    in a notebook), or None without tqdm."""
    try:
        import tqdm
    except ImportError:
        return None
    try:
        import ipywidgets  # noqa: F401
    except ImportError:
        return tqdm.tqdm
    from tqdm.auto import tqdm as auto

    return auto


def watcher(progress: ProgressArg) -> Tuple[Optional[Watcher], Callable[[], None]]:
    """The callable the native module calls with ``(stage, done, total)``,
    and what closes it. ``progress`` is True (a tqdm bar if tqdm is
    installed), False or None (quiet), or a callable of that signature."""
    if callable(progress):
        return progress, lambda: None
    if progress is not None and not is_bool(progress):
        from .errors import SettingError

        raise SettingError(
            f"progress {progress!r} must be True, False, None or a callable of (stage, done, total)"
        )
    if not progress:
        return None, lambda: None
    tqdm = _tqdm()
    if tqdm is None:
        return None, lambda: None
    bars: dict = {}

    def show(stage: str, done: int, total: int) -> None:
        if total <= 1:
            # One step (a trace's single reference run): a bar would only
            # read "0.00it".
            return
        bar = bars.get("bar")
        if bar is None or bars.get("stage") != stage:
            if bar is not None:
                bar.close()
            bar = tqdm(
                total=total or None,
                desc=stage,
                unit=_UNITS.get(stage, "it"),
                unit_scale=True,
                leave=False,
            )
            bars.update(bar=bar, stage=stage)
        bar.n = done
        bar.refresh()

    def close() -> None:
        bar = bars.pop("bar", None)
        if bar is not None:
            bar.close()

    return show, close
