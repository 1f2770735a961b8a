"""The ``.slidemap`` accessor of an xarray DataArray: ``plot()`` draws a
map's classes (a regime, the dynamics, a basin map's attractors) by name,
in its figure's colours, and any other variable as xarray draws it."""

from __future__ import annotations

import numpy as np
import xarray as xr


@xr.register_dataarray_accessor("slidemap")
class SlidemapAccessor:
    """What slidemap adds to a map's variables (``ds["regime"].slidemap``)."""

    def __init__(self, array: xr.DataArray):
        self._array = array

    def plot(self, ax=None, **kwargs):
        """Draws the variable on its map's axes: a categorical one (its
        attributes ``flag_values``, ``flag_meanings`` and ``flag_colors``)
        in its classes' colours, with a colour bar that names each class
        (the names as the table writes them); any other as
        ``DataArray.plot`` draws it. Keywords go to ``DataArray.plot``;
        its artist is returned."""
        array = self._array
        attrs = array.attrs
        if "flag_values" not in attrs or "flag_colors" not in attrs:
            return array.plot(ax=ax, **kwargs)
        from matplotlib.colors import BoundaryNorm, ListedColormap

        values = np.asarray(attrs["flag_values"])
        names = attrs.get("categories") or attrs["flag_meanings"].split()
        colours = attrs["flag_colors"].split()
        # One colour a code, each code in the middle of its own band.
        bounds = np.append(values - 0.5, values[-1] + 0.5)
        artist = array.plot(
            ax=ax,
            cmap=ListedColormap(colours),
            norm=BoundaryNorm(bounds, len(colours)),
            add_colorbar=True,
            cbar_kwargs={"ticks": values, "label": attrs.get("long_name", array.name)},
            **kwargs,
        )
        artist.colorbar.ax.set_yticklabels([str(n) for n in names])
        return artist
