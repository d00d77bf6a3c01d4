"""Heat maps of a study's errors: :func:`plot_error_map`."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .point import STATUS_FAILED


def plot_error_map(
    ds,
    variant: str | None = None,
    x: str | None = None,
    y: str | None = None,
    *,
    ax=None,
    log: bool = True,
    vmin: float | None = None,
    vmax: float | None = None,
    **kwargs,
):
    """Heat map of ``max_abs_E`` of one variant over two grid parameters.

    Parameters
    ----------
    ds : xarray.Dataset
        A study (:func:`run_study`, :func:`open_study`).
    variant : str, optional
        Default the first.
    x, y : str, optional
        Grid dimensions for the axes (default the first two); other grid dimensions are reduced
        by the maximum (the title says so).  The ticks are at the grid values (up to 12 of them),
        the title names the model, the variant and the Ω range.
    ax : matplotlib Axes, optional
    log : bool
        Colour on a log scale.
    vmin, vmax : float, optional
        Colour limits (default: the finite range of the map); give the same to compare panels.
    **kwargs
        Passed to ``pcolormesh``.  Cells without a value because the point or this variant's
        sweep failed are marked with a black ×.

    Returns
    -------
    matplotlib.collections.QuadMesh
    """
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt

    grid_dims = [d for d in ds["max_abs_E"].dims if d != "variant"]
    if len(grid_dims) < 2:
        raise ParameterError(f"plot_error_map: the study needs two grid parameters, it has {grid_dims}")
    x = x or grid_dims[0]
    y = y or grid_dims[1]
    for name in (x, y):
        if name not in grid_dims:
            raise ParameterError(f"plot_error_map: {name!r} is not a grid dimension ({', '.join(grid_dims)})")
    variant = variant if variant is not None else str(ds["variant"].values[0])
    da = ds["max_abs_E"].sel(variant=variant)
    rest = [d for d in grid_dims if d not in (x, y)]
    if rest:
        da = da.max(rest)
    da = da.transpose(y, x)
    if ax is None:
        _, ax = plt.subplots()
    vals = da.values
    finite = vals[np.isfinite(vals) & (vals > 0)]
    lo = vmin if vmin is not None else (finite.min() if finite.size else None)
    hi = vmax if vmax is not None else (finite.max() if finite.size else None)
    norm = mcolors.LogNorm(vmin=lo, vmax=hi) if (log and lo is not None) else mcolors.Normalize(vmin=lo, vmax=hi)
    xs, ys = ds[x].values, ds[y].values
    mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(vals), shading="nearest", norm=norm, **kwargs)
    # × where this variant has no value because its point (or its sweep) failed
    missing = ds["max_abs_E"].sel(variant=variant).isnull() & (ds["status"] == STATUS_FAILED)
    if rest:
        missing = missing.any(rest)
    failed = missing.transpose(y, x).values
    for j, i in zip(*np.nonzero(failed)):
        ax.plot(xs[i], ys[j], marker="x", color="k", ms=6, ls="none")
    ax.set_xlabel(ds[x].attrs.get("long_name", x))
    ax.set_ylabel(ds[y].attrs.get("long_name", y))
    for axis, vals_ in ((ax.xaxis, xs), (ax.yaxis, ys)):  # ticks at the grid values (at most 12 labelled)
        if np.issubdtype(np.asarray(vals_).dtype, np.number) and len(vals_) <= 12:
            axis.set_ticks(vals_, [f"{v:g}" for v in vals_])
    om = ds["omega"].values if "omega" in ds else np.zeros(0)
    model = ds.attrs.get("model") or ds.attrs.get("system_file") or "study"
    title = f"{model}: max |E(Ω)| of {variant}"
    if om.size:
        title += f", Ω = {om.min():g} … {om.max():g}"
    if rest:
        title += f"\n(max over {', '.join(rest)})"
    ax.set_title(title, fontsize=10)
    ax.figure.colorbar(mesh, ax=ax, label="max |E|")
    return mesh
