"""FRC files and datasets: CSV/netCDF writing and reading, and the error metric E(Ω) of Eq. (60).

Works on any FRC result by duck typing — a sweep (:class:`~pwlreduce.frc.SweepResult`: ``omega``,
``period``, ``maxima``, ``minima``, ``z_end``, ``y_end``, ``output_names``, ``state_names``,
``method``, ``attrs``) or a continuation (:class:`~pwlreduce.branches.ContinuationResult`, which also has
``branch``, ``stable``, ``special_points`` and its own ``to_dataset``) — so it imports neither
:mod:`pwlreduce.frc` nor :mod:`pwlreduce.branches`.  CSV files are written and read with the
standard library and numpy; xarray is imported only for netCDF files and for
:func:`to_xarray`/:func:`stack_frcs`/:func:`read_frc`/:func:`frc_error`, which return datasets.

Datasets follow one convention (also :meth:`pwlreduce.engine.Trajectory.to_xarray`): the lifted
outputs (the full state in the user's coordinates, the same for a model and its ROMs) are the
dimension ``output``, the model's own states (fewer for a ROM) the dimension ``state``.  (Before,
the FRC datasets named these ``state`` and ``component``; :func:`read_frc` renames a netCDF file
written so.)  Every variable and coordinate has a ``long_name`` attribute and, where the quantity has a unit the
package knows, ``units`` (``omega``: rad/s, ``period``: forcing periods, multipliers: 1; the states
are in the user's units, which a system does not declare, so state-valued variables carry no
``units``); an FRC has a scalar coordinate ``variant`` (``"full"``, ``"min"``, …; no ``variant``
attribute) so that :func:`stack_frcs`, or a plain ``xr.concat(..., dim="variant")`` of sweep
datasets, can stack several along a ``variant`` dimension.

CSV header: ``omega,period,<state>_max,<state>_min,...`` (a continuation adds ``branch,stable``
and writes its special points to ``<stem>.special.csv`` with the header
``kind,omega,index,branch,element`` (element: the system element whose surface a grazing grazes),
and the points where a reduced model's internal surfaces change their crossings, which are no
grazings of the system, to ``<stem>.internal.csv`` with the header ``omega,index,branch,surface``).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .._util import DIMENSION_ATTRS, atomic_write
from ..errors import ParameterError

__all__ = [
    "result_column",
    "model_attrs",
    "to_xarray",
    "to_dataset",
    "stack_frcs",
    "VARIABLE_ATTRS",
    "write_frc",
    "read_frc",
    "read_frc_table",
    "frc_error",
    "frc_error_table",
    "frc_amplitude_error_table",
    "ERROR_MEASURES",
    "write_error",
]


# ------------------------------------------------------------------------------------------------
# result helpers
# ------------------------------------------------------------------------------------------------
def result_column(res, name: str) -> np.ndarray:
    """A CSV column of a result by name: ``omega``, ``period``, ``<state>_max``, ``<state>_min``.

    Returns
    -------
    ndarray, shape (n_omega,)

    Raises
    ------
    ParameterError
        For an unknown column (the message lists the columns).
    """
    if name in ("omega", "period"):
        return getattr(res, name)
    stem, _, kind = name.rpartition("_")
    if kind in ("max", "min") and stem in res.output_names:
        i = res.output_names.index(stem)
        return (res.maxima if kind == "max" else res.minima)[:, i]
    raise ParameterError(
        f"unknown column {name!r}; columns: omega, period, " + ", ".join(f"{s}_max, {s}_min" for s in res.output_names)
    )


def model_attrs(model) -> dict:
    """Metadata of a model for a result's ``attrs``: model name, ε, params (JSON), variant, order."""
    attrs: dict[str, Any] = {}
    sysm = getattr(model, "system", None)
    if sysm is not None:
        attrs["model"] = str(getattr(sysm, "name", ""))
        attrs["eps"] = float(sysm.eps)
        params = dict(getattr(sysm, "params", {}) or {})
        if params:
            attrs["params"] = json.dumps({str(k): float(v) for k, v in params.items()})
    variant = getattr(model, "variant", None)
    if variant is not None:
        attrs["variant"] = str(variant)
    order = getattr(model, "order", None)
    if order is not None and getattr(model, "kind", "full") != "full":
        attrs["order"] = str(order)
    return attrs


def _is_dataset(obj) -> bool:
    return type(obj).__module__.split(".")[0] == "xarray"


def _is_sweep(res) -> bool:
    return getattr(res, "method", None) in ("sweep-up", "sweep-down") and hasattr(res, "z_end")


# ------------------------------------------------------------------------------------------------
# datasets
# ------------------------------------------------------------------------------------------------
#: ``long_name`` (short: xarray builds axis labels from it, ``long_name [units]``), a ``description``
#: with the details and (where known) ``units`` of the variables and coordinates of the FRC datasets
VARIABLE_ATTRS = {
    "omega": {"long_name": "forcing frequency Ω", "units": "rad/s"},
    **DIMENSION_ATTRS,
    "floquet": {"long_name": "Floquet multiplier index"},
    "variant": {"long_name": "model variant", "description": "full, or the reduced model's rule"},
    "maxima": {
        "long_name": "maximum",
        "description": "of the output over the recorded window (a continuation: the orbit)",
    },
    "minima": {
        "long_name": "minimum",
        "description": "of the output over the recorded window (a continuation: the orbit)",
    },
    "period": {
        "long_name": "least period",
        "units": "forcing periods",
        "description": "of the response (0: none detected)",
    },
    "z_end": {"long_name": "end state", "description": "model state at the end of the frequency's window"},
    "y_end": {
        "long_name": "lifted end state",
        "description": "output (lifted full state) at the end of the frequency's window",
    },
    "z0": {"long_name": "orbit state at t = 0"},
    "stable": {"long_name": "stable", "description": "all Floquet multipliers inside the unit circle"},
    "branch": {"long_name": "branch id"},
    "on_grid": {"long_name": "on the grid", "description": "point solved at a grid frequency"},
    "arclength": {"long_name": "pseudo-arclength", "description": "along the branch"},
    "multiplier_real": {"long_name": "Re(Floquet multiplier)", "units": "1"},
    "multiplier_imag": {"long_name": "Im(Floquet multiplier)", "units": "1"},
    "special_kind": {"long_name": "special point kind"},
    "special_omega": {
        "long_name": "special point Ω",
        "units": "rad/s",
        "description": "forcing frequency of the special point",
    },
    "special_index": {"long_name": "special point row", "description": "row of the special point (index along omega)"},
    "special_branch": {"long_name": "special point branch"},
    "special_element": {
        "long_name": "grazed element",
        "description": "system element whose switching surface a grazing grazes (else empty)",
    },
    "internal_omega": {
        "long_name": "internal point Ω",
        "units": "rad/s",
        "description": "forcing frequency where a reduced model's internal surface changes its crossings (no grazing "
        "of the system)",
    },
    "internal_index": {"long_name": "internal point row", "description": "index along omega"},
    "internal_branch": {"long_name": "internal point branch"},
    "internal_surface": {
        "long_name": "internal surface",
        "description": "internal surface(s) of the reduced model (differences of pieces)",
    },
}


def _renamed(ds):
    """An FRC dataset in the current names: one with the former names (lifted outputs on ``state``,
    model states on ``component``) renamed to ``output`` and ``state``; else ``ds`` itself."""
    if "maxima" in ds and "state" in ds["maxima"].dims and "output" not in ds.dims:
        ds = ds.rename({"state": "output"})
        if "component" in ds.dims or "component" in ds.variables:
            ds = ds.rename({"component": "state"})
        for name, new in (("output", "output"), ("state", "state")):
            if name in ds.variables:
                ds[name].attrs.update(VARIABLE_ATTRS[new])
    return ds


def annotate(ds, variant: str | None = None):
    """Add the :data:`VARIABLE_ATTRS` of every variable and coordinate and the scalar coordinate
    ``variant`` (default: ``ds.attrs["variant"]``, else ``"full"``) to an FRC dataset; returns it.
    The ``variant`` attribute is removed (the coordinate holds it)."""
    if "variant" not in ds.coords:
        ds = ds.assign_coords(variant=str(variant if variant is not None else ds.attrs.get("variant", "full")))
    ds.attrs.pop("variant", None)
    for name in list(ds.variables):
        for k, v in VARIABLE_ATTRS.get(str(name), {}).items():
            ds[name].attrs.setdefault(k, v)
    return ds


def to_xarray(result, *, model_states: bool = False):
    """An ``xarray.Dataset`` with dimensions ``omega`` and ``output`` (and the coordinate ``variant``).

    Variables: ``maxima``, ``minima`` (omega, output), ``period`` (omega), and of a sweep the lifted
    end state ``y_end`` (omega, output) — the outputs are the same for a model and its ROMs, so the
    datasets of a full model and of its ROMs on one grid concatenate along ``variant`` with a plain
    ``xr.concat``; with ``model_states=True`` also the model state ``z_end`` (omega, state) of a
    sweep (a ROM has fewer states).  For continuation results ``branch``, ``stable``, ``on_grid``,
    ``arclength`` (omega), the Floquet multipliers ``multiplier_real``/``multiplier_imag`` (omega,
    floquet), the orbit's initial state ``z0`` (omega, state), and the special points
    ``special_kind``, ``special_omega``, ``special_index``, ``special_branch`` (special).  Attributes
    as in the module docstring.  A dataset is returned as it is (one in the former names, ``state``
    for the outputs and ``component`` for the model states, renamed).
    """
    import xarray as xr

    if isinstance(result, xr.Dataset):
        return _renamed(result)
    if hasattr(result, "to_xarray") and not _is_sweep(result):
        return result.to_xarray()
    data = {
        "maxima": (("omega", "output"), np.asarray(result.maxima)),
        "minima": (("omega", "output"), np.asarray(result.minima)),
        "period": (("omega",), np.asarray(result.period, dtype=np.int64)),
    }
    coords: dict[str, Any] = {"omega": np.asarray(result.omega, float), "output": list(result.output_names)}
    if getattr(result, "y_end", None) is not None:
        data["y_end"] = (("omega", "output"), np.asarray(result.y_end))
    if model_states:
        data["z_end"] = (("omega", "state"), np.asarray(result.z_end))
        coords["state"] = list(result.state_names)
    ds = xr.Dataset(data, coords=coords, attrs={k: v for k, v in result.attrs.items()})
    ds.attrs["method"] = result.method
    return annotate(ds)


#: the former name of :func:`to_xarray`
to_dataset = to_xarray


def stack_frcs(frcs):
    """Stack FRCs of several models into one ``xarray.Dataset`` along a new dimension ``variant``.

    Parameters
    ----------
    frcs : mapping name → result or dataset
        e.g. ``{"full": sweep_full, "max": sweep_max}``; the names become the ``variant``
        coordinate.  All must share the ``omega`` coordinate (the same grid, in the same order)
        and the ``output`` names (the lifted outputs are the same for a model and its ROMs).

    Returns
    -------
    xarray.Dataset
        The variables on ``omega`` and ``output`` only (``maxima``, ``minima``, ``period``, a
        sweep's ``y_end``, and a continuation's ``stable``, ``branch``, …), each with a leading
        ``variant`` dimension.  The model states (``z_end``, ``z0`` on ``state``), the multipliers
        (``floquet``) and the special points are dropped: a ROM has fewer states than the full
        model.  Attributes that differ between the inputs are dropped.

    Raises
    ------
    ParameterError
        For an empty mapping, or inputs on different grids or with different outputs.
    """
    import xarray as xr

    if not frcs:
        raise ParameterError("stack_frcs: argument 'frcs' must name at least one FRC, got none")
    parts = []
    first = None
    for name, res in frcs.items():
        ds = to_xarray(res)
        keep = [v for v in ds.data_vars if set(ds[v].dims) <= {"omega", "output"}]
        ds = ds[keep].drop_vars("variant", errors="ignore")
        if first is None:
            first = (name, ds)
        else:
            ref_name, ref = first
            if ds.sizes.get("omega") != ref.sizes.get("omega") or not np.array_equal(
                ds["omega"].values, ref["omega"].values
            ):
                raise ParameterError(
                    f"stack_frcs: {name!r} is not on the frequency grid of {ref_name!r}; compute them on one "
                    "grid (or compare with frc_error)"
                )
            if list(ds["output"].values) != list(ref["output"].values):
                raise ParameterError(
                    f"stack_frcs: {name!r} has the outputs {list(map(str, ds['output'].values))}, "
                    f"{ref_name!r} has {list(map(str, ref['output'].values))}"
                )
        parts.append(ds)
    out = xr.concat(parts, dim="variant", combine_attrs="drop_conflicts", coords="minimal", compat="override")
    out = out.assign_coords(variant=[str(k) for k in frcs])
    out.attrs.pop("variant", None)
    return annotate(out)


# ------------------------------------------------------------------------------------------------
# columns, with or without xarray
# ------------------------------------------------------------------------------------------------
def _table(result) -> dict:
    """The CSV content of a result or dataset: {"names", "cols", "special", "internal"} (special:
    rows (kind, Ω, index, branch, element), internal: rows (Ω, index, branch, surface), or [])."""
    names = ["omega", "period"]
    if _is_dataset(result):
        ds = _renamed(result)
        cols = [ds["omega"].values, ds["period"].values]
        for i, s in enumerate(ds["output"].values):
            names += [f"{s}_max", f"{s}_min"]
            cols += [ds["maxima"].values[:, i], ds["minima"].values[:, i]]
        if "branch" in ds:
            names += ["branch", "stable"]
            cols += [ds["branch"].values, ds["stable"].values]
        special, internal = [], []
        if "special_kind" in ds and ds.sizes.get("special", 0):
            n_sp = ds.sizes["special"]
            elements = ds["special_element"].values if "special_element" in ds else [""] * n_sp
            special = list(
                zip(
                    ds["special_kind"].values,
                    ds["special_omega"].values,
                    ds["special_index"].values,
                    ds["special_branch"].values,
                    elements,
                )
            )
        if "internal_omega" in ds and ds.sizes.get("internal", 0):
            internal = list(
                zip(
                    ds["internal_omega"].values,
                    ds["internal_index"].values,
                    ds["internal_branch"].values,
                    ds["internal_surface"].values,
                )
            )
        return {"names": names, "cols": cols, "special": special, "internal": internal}
    # the arrays (and dtypes) to_dataset would store
    cols = [np.asarray(result.omega, float), np.asarray(result.period, dtype=np.int64)]
    maxima, minima = np.asarray(result.maxima), np.asarray(result.minima)
    for i, s in enumerate(result.output_names):
        names += [f"{s}_max", f"{s}_min"]
        cols += [maxima[:, i], minima[:, i]]
    special, internal = [], []
    if hasattr(result, "branch") and not _is_sweep(result):
        names += ["branch", "stable"]
        cols += [np.asarray(result.branch).astype(np.int64), np.asarray(result.stable).astype(bool)]
        special = [
            (str(s.kind), float(s.omega), int(s.index), int(s.branch), str(s.info.get("element") or ""))
            for s in result.special_points
        ]
        internal = [
            (float(s.omega), int(s.index), int(s.branch), "; ".join(s.info.get("surfaces", ())))
            for s in getattr(result, "internal_points", ())
        ]
    return {"names": names, "cols": cols, "special": special, "internal": internal}


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "True" if v else "False"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v)) if np.isfinite(v) else "nan"


def _write_text(path: Path, lines: list[str]) -> None:
    atomic_write(path, "\n".join(lines) + "\n")


# ------------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------------
def write_frc(result, path) -> Path:
    """Write an FRC to ``path``: netCDF for ``.nc``, CSV for ``.csv`` (header ``omega,period,x1_max,...``).

    A continuation CSV adds the columns ``branch,stable``; its special points (kind, Ω, row index,
    branch, the element of a grazing) go to a second file ``<stem>.special.csv`` next to it, and its
    internal points (a reduced model's internal surfaces, ``ContinuationResult.internal_points``:
    Ω, row index, branch, surface) to ``<stem>.internal.csv``.  A CSV is written without xarray.

    Raises
    ------
    ParameterError
        For a suffix other than ``.csv`` or ``.nc``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".nc":
        out = to_xarray(result).copy()
        for k, v in list(out.attrs.items()):
            if isinstance(v, (bool, np.bool_)):
                out.attrs[k] = int(v)
            elif v is None:
                del out.attrs[k]
        if "stable" in out:
            out["stable"] = out["stable"].astype(np.int8)
            out["stable"].attrs["flag_values"] = "0: unstable, 1: stable"
        if "on_grid" in out:
            out["on_grid"] = out["on_grid"].astype(np.int8)
        atomic_write(path, lambda tmp: out.to_netcdf(tmp, engine="h5netcdf"), needs_bytes=int(out.nbytes))
        return path
    if suffix != ".csv":
        raise ParameterError(f"FRC output file must end in .csv or .nc, got {path.name!r}")
    table = _table(result)
    lines = [",".join(table["names"])]
    for row in zip(*table["cols"]):
        lines.append(",".join(_fmt(v) for v in row))
    _write_text(path, lines)
    if table["special"]:
        sp = path.with_name(path.stem + ".special.csv")
        rows = ["kind,omega,index,branch,element"]
        for kd, om, ix, br, el in table["special"]:
            rows.append(f"{kd},{_fmt(float(om))},{int(ix)},{int(br)},{_csv_text(el)}")
        _write_text(sp, rows)
    if table.get("internal"):
        rows = ["omega,index,branch,surface"]
        for om, ix, br, sf in table["internal"]:
            rows.append(f"{_fmt(float(om))},{int(ix)},{int(br)},{_csv_text(sf)}")
        _write_text(path.with_name(path.stem + ".internal.csv"), rows)
    return path


def _csv_text(value) -> str:
    """A text field of a CSV row, quoted when it holds a comma or a quote (surface names can)."""
    text = str(value)
    return '"' + text.replace('"', '""') + '"' if ("," in text or '"' in text) else text


class FrcTable(dict):
    """An FRC read from a CSV file as plain arrays (no xarray).

    Keys: ``omega`` (n_omega,), ``state`` (list of names), ``maxima``/``minima`` (n_omega,
    n_state), and where present ``period``, ``branch`` (int64) and ``stable`` (bool), each
    (n_omega,).  ``source`` is the path.
    """


def read_frc_table(path) -> FrcTable:
    """Read an FRC CSV written by :func:`write_frc` as plain arrays (see :class:`FrcTable`).

    Raises
    ------
    ParameterError
        For a file that is not such a CSV (the message names the problem).
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    if path.suffix.lower() != ".csv":
        raise ParameterError(f"FRC file must end in .csv or .nc, got {path.name!r}")
    text = path.read_text().strip().splitlines()
    if not text:
        raise ParameterError(f"FRC file {path} is empty")
    header = [h.strip() for h in text[0].split(",")]
    if header[:1] != ["omega"]:
        raise ParameterError(f"FRC file {path}: the first column must be 'omega', got {header[:1]}")
    rows = [line.split(",") for line in text[1:] if line.strip()]
    if any(len(r) != len(header) for r in rows):
        raise ParameterError(f"FRC file {path}: every row must have {len(header)} fields")
    data = {h: [r[i].strip() for r in rows] for i, h in enumerate(header)}
    states = [h[:-4] for h in header if h.endswith("_max") and f"{h[:-4]}_min" in header]
    if not states:
        raise ParameterError(f"FRC file {path}: no '<state>_max,<state>_min' columns")
    out = FrcTable(
        omega=np.array(data["omega"], dtype=float),
        state=states,
        maxima=np.array([data[f"{s}_max"] for s in states], dtype=float).T.reshape(-1, len(states)),
        minima=np.array([data[f"{s}_min"] for s in states], dtype=float).T.reshape(-1, len(states)),
        source=str(path),
    )
    if "period" in data:
        out["period"] = np.array(data["period"], dtype=float).astype(np.int64)
    if "branch" in data:
        out["branch"] = np.array(data["branch"], dtype=float).astype(np.int64)
    if "stable" in data:
        out["stable"] = np.array([v.lower() in ("true", "1", "1.0") for v in data["stable"]])
    return out


def read_frc(path):
    """Read an FRC written by :func:`write_frc` (CSV or netCDF) as an ``xarray.Dataset``.

    The outputs are the dimension ``output`` (the model states, in a netCDF file, ``state``); a
    netCDF file written in the former names (outputs on ``state``, model states on ``component``)
    is renamed to these, and a ``variant`` attribute beside the ``variant`` coordinate is dropped.
    """
    import xarray as xr

    path = Path(path)
    if path.suffix.lower() == ".nc":
        ds = _renamed(xr.load_dataset(path, engine="h5netcdf"))
        if "variant" in ds.coords:
            ds.attrs.pop("variant", None)
        if "stable" in ds:
            ds["stable"] = ds["stable"].astype(bool)
        if "on_grid" in ds:
            ds["on_grid"] = ds["on_grid"].astype(bool)
        return ds
    t = read_frc_table(path)
    vars_ = {"maxima": (("omega", "output"), t["maxima"]), "minima": (("omega", "output"), t["minima"])}
    for name in ("period", "branch", "stable"):
        if name in t:
            vars_[name] = (("omega",), t[name])
    return xr.Dataset(vars_, coords={"omega": t["omega"], "output": t["state"]}, attrs={"source": t["source"]})


# ------------------------------------------------------------------------------------------------
# error metric (Eq. 60)
# ------------------------------------------------------------------------------------------------
def _amplitude_columns(src, name: str) -> dict:
    """{"state", "omega", "maxima", "minima", "period" (or None), "ok", "branched"} of a result,
    dataset, table or FRC file path (the argument ``name``: a ParameterError for anything else)."""
    if not isinstance(src, (str, Path, FrcTable)) and not _is_dataset(src) and not hasattr(src, "maxima"):
        raise ParameterError(
            f"argument {name!r} must be an FRC: a SweepResult, a ContinuationResult, an xarray.Dataset or the "
            f"path of an FRC file, got {type(src).__name__}"
        )
    if isinstance(src, (str, Path)):
        src = read_frc_table(src) if Path(src).suffix.lower() == ".csv" else read_frc(src)
    if isinstance(src, FrcTable):
        ok = np.ones(src["omega"].size, bool)
        if "stable" in src:
            ok &= src["stable"].astype(bool)
        return {
            "state": list(src["state"]),
            "omega": src["omega"],
            "maxima": src["maxima"],
            "minima": src["minima"],
            "period": src.get("period"),
            "ok": ok,
            "branched": "branch" in src,
        }
    if _is_sweep(src) and not _is_dataset(src):  # the columns of its dataset, without importing xarray
        omega = np.asarray(src.omega, float)
        return {
            "state": [str(n) for n in src.output_names],
            "omega": omega,
            "maxima": np.asarray(src.maxima),
            "minima": np.asarray(src.minima),
            "period": np.asarray(src.period),
            "ok": np.ones(omega.size, bool),
            "branched": False,
        }
    ds = _renamed(src) if _is_dataset(src) else to_xarray(src)
    ok = np.ones(ds["omega"].size, bool)
    if "stable" in ds:
        ok &= ds["stable"].values.astype(bool)
    if "on_grid" in ds:
        ok &= ds["on_grid"].values.astype(bool)
    return {
        "state": [str(s) for s in ds["output"].values],
        "omega": ds["omega"].values,
        "maxima": ds["maxima"].values,
        "minima": ds["minima"].values,
        "period": ds["period"].values if "period" in ds else None,
        "ok": ok,
        "branched": "branch" in ds,
    }


def _amplitude_by_omega(cols: dict, state: str, rtol: float) -> dict:
    """{rounded Ω key: (Ω, max of ``state``)}; several rows at one Ω (a continuation) → the largest stable one."""
    if state not in cols["state"]:
        raise ParameterError(f"state {state!r} is not in the FRC; states: {', '.join(cols['state'])}")
    u = cols["maxima"][:, cols["state"].index(state)]
    out: dict = {}
    for w, v, good in zip(cols["omega"], u, cols["ok"]):
        if not good:
            continue
        key = _omega_key(w, rtol)
        if key not in out or v > out[key][1]:
            out[key] = (float(w), float(v))
    return out


def _omega_key(w: float, rtol: float) -> int:
    return int(round(float(w) / rtol))


def frc_error_table(ref, other, state: str = "x1", *, rtol: float = 1e-9) -> dict:
    """:func:`frc_error` as plain arrays: {"omega", "E", "u_ref", "u_other"} (each (n,)) and "attrs".

    CSV inputs are read without xarray.
    """
    cols = [_amplitude_columns(ref, "ref"), _amplitude_columns(other, "other")]
    a, b = (_amplitude_by_omega(c, state, rtol) for c in cols)
    keys = sorted(set(a) & set(b), key=lambda k: a[k][0])
    if not any(c["branched"] for c in cols) and set(a) != set(b):
        only_a = sorted(v[0] for k, v in a.items() if k not in b)[:3]
        only_b = sorted(v[0] for k, v in b.items() if k not in a)[:3]
        raise ParameterError(
            f"frc_error: the two FRCs are not on the same frequency grid: {len(keys)} of the {len(a)} frequencies "
            f"of REF and the {len(b)} of OTHER match (only in REF: {only_a}…, only in OTHER: {only_b}…); "
            "compute them on one grid"
        )
    if not keys:
        raise ParameterError("frc_error: the two FRCs have no frequency in common")
    # a continuation's path points between grid frequencies are not compared; a sweep's grid must be covered
    for label, mine, col, theirs in (("REF", a, cols[0], b), ("OTHER", b, cols[1], a)):
        if not col["branched"] and len(keys) < len(mine):
            missing = sorted(v[0] for k, v in mine.items() if k not in theirs)[:3]
            warnings.warn(
                f"frc_error: E(Ω) on {len(keys)} of the {len(mine)} frequencies of {label}: the other FRC (a "
                f"continuation) has no stable point at the rest ({missing}…)",
                stacklevel=2,
            )
    om = np.array([a[k][0] for k in keys])
    u = np.array([a[k][1] for k in keys])
    ut = np.array([b[k][1] for k in keys])
    with np.errstate(divide="ignore", invalid="ignore"):
        E = (u - ut) / u
    return {
        "omega": om,
        "E": E,
        "u_ref": u,
        "u_other": ut,
        "attrs": {"state": state, "definition": "E = (u - u_tilde) / u (Eq. 60)"},
    }


def frc_error(ref, other, state: str = "x1", *, rtol: float = 1e-9):
    """The relative amplitude error E(Ω) = (u(Ω) − ũ(Ω)) / u(Ω) of Eq. (60).

    u is the maximum of ``state`` over the recorded window in the reference FRC ``ref`` (the full
    model), ũ the same in ``other`` (a ROM), on the frequencies the two have in common (matched to
    ``rtol``·1 in Ω).  Sweeps must be on the same grid.  A continuation result contributes, at each
    grid frequency, its largest *stable* maximum there.

    Parameters
    ----------
    ref, other : SweepResult, ContinuationResult, xarray.Dataset, or path of an FRC file
    state : str
    rtol : float
        Frequencies closer than this are the same grid point.

    Returns
    -------
    xarray.Dataset
        Variable ``E`` on dimension ``omega`` (also ``u_ref``, ``u_other``).
    """
    import xarray as xr

    t = frc_error_table(ref, other, state, rtol=rtol)
    return xr.Dataset(
        {k: (("omega",), t[k]) for k in ("E", "u_ref", "u_other")}, coords={"omega": t["omega"]}, attrs=t["attrs"]
    )


#: ``pwlreduce error --measure``: the paper's Eq. (60), or the peak-normalised amplitude error
ERROR_MEASURES = ("eq60", "amplitude")


def frc_amplitude_error_table(ref, other, state: str = "x1", *, rtol: float = 1e-9) -> dict:
    """The peak-normalised amplitude error of an FRC against a reference, as plain arrays.

    With A(Ω) = (max − min)/2 of ``state`` over the recorded window (half its peak-to-peak value)
    in the reference FRC ``ref`` (the full model) and Ã(Ω) in ``other`` (a ROM),

        E(Ω) = |Ã(Ω) − A(Ω)| / max_Ω' A(Ω'),       E = max_Ω E(Ω),

    over Ω₁, the frequencies where the reference's response is period 1 (a continuation: its
    stable period-1 rows on the grid, the largest A where several coexist; ``other`` contributes
    its largest stable Ã there).  Unlike Eq. (60), which divides by u(Ω) itself, it stays finite
    where a mean offset brings the maximum of the state near zero, and it leaves out the
    frequencies where the reference is not period 1 (sub- and superharmonic responses, a period not
    detected), where an amplitude says little.  What is left out is returned, never dropped
    silently.

    Returns
    -------
    dict
        ``omega``, ``E``, ``A_ref``, ``A_other`` (each (n,), on Ω₁ ∩ the frequencies of ``other``),
        ``E_max`` and ``omega_max`` (the largest E(Ω) and where), ``peak`` (max A over Ω₁),
        ``left_out`` ({Ω: reason} of the reference's frequencies not used) and ``attrs``.

    Raises
    ------
    ParameterError
        For an unknown state, a reference without the ``period`` column, sweeps on different grids,
        or no period-1 frequency in common.
    """
    cols = [_amplitude_columns(ref, "ref"), _amplitude_columns(other, "other")]
    for label, c in (("REF", cols[0]), ("OTHER", cols[1])):
        if state not in c["state"]:
            raise ParameterError(f"state {state!r} is not in the FRC {label}; states: {', '.join(c['state'])}")
    if cols[0]["period"] is None:
        raise ParameterError(
            "the amplitude measure needs the 'period' column of REF (the period-1 frequencies of the full model)"
        )

    def by_omega(c: dict, period_one: bool) -> tuple[dict, dict]:
        i = c["state"].index(state)
        amp = 0.5 * (np.asarray(c["maxima"], float)[:, i] - np.asarray(c["minima"], float)[:, i])
        out: dict = {}
        reason: dict = {}
        for k, (w, a, good) in enumerate(zip(c["omega"], amp, c["ok"])):
            key = _omega_key(w, rtol)
            if not good:
                reason.setdefault(key, (float(w), "no stable point"))
                continue
            if period_one and int(c["period"][k]) != 1:
                k_per = int(c["period"][k])  # (a stable orbit's period says more than an unstable row)
                reason[key] = (float(w), f"period {k_per}" if k_per > 0 else "no period detected")
                continue
            if key not in out or a > out[key][1]:
                out[key] = (float(w), float(a))
        return out, {key: v for key, v in reason.items() if key not in out}

    a, why_a = by_omega(cols[0], True)
    b, _ = by_omega(cols[1], False)
    all_a = {_omega_key(w, rtol): float(w) for w in cols[0]["omega"]}
    all_b = {_omega_key(w, rtol): float(w) for w in cols[1]["omega"]}
    if not any(c["branched"] for c in cols) and set(all_a) != set(all_b):
        raise ParameterError(
            f"the amplitude measure: the two FRCs are not on the same frequency grid ({len(set(all_a) & set(all_b))} "
            f"of the {len(all_a)} frequencies of REF are in OTHER); compute them on one grid"
        )
    # the grid compared: a sweep's frequencies (a continuation's path points between them are not
    # compared), or those two continuations both solved
    if not cols[0]["branched"]:
        grid = all_a
    elif not cols[1]["branched"]:
        grid = all_b
    else:
        grid = {k: w for k, w in all_a.items() if k in all_b}
    left_out: dict = {}
    for key, w in grid.items():
        if key in a and key in b:
            continue
        if key in a:
            left_out[a[key][0]] = "no stable point of OTHER"
        elif key in why_a:
            left_out[why_a[key][0]] = why_a[key][1]
        else:
            left_out[w] = "not in REF"
    keys = sorted((k for k in grid if k in a and k in b), key=lambda k: a[k][0])
    if not keys:
        raise ParameterError(
            "the amplitude measure: no frequency where REF is period 1 and OTHER has a stable point "
            f"({len(left_out)} left out)"
        )
    om = np.array([a[k][0] for k in keys])
    A = np.array([a[k][1] for k in keys])
    At = np.array([b[k][1] for k in keys])
    peak = float(np.max(A))
    with np.errstate(divide="ignore", invalid="ignore"):
        E = np.abs(At - A) / peak
    i = int(np.nanargmax(E)) if np.any(np.isfinite(E)) else 0
    return {
        "omega": om,
        "E": E,
        "A_ref": A,
        "A_other": At,
        "E_max": float(E[i]),
        "omega_max": float(om[i]),
        "peak": peak,
        "left_out": dict(sorted(left_out.items())),
        "attrs": {
            "state": state,
            "measure": "amplitude",
            "definition": "E = |A_other - A_ref| / max A_ref, A = (max - min)/2, on the period-1 frequencies of REF",
            "E_max": float(E[i]),
            "omega_max": float(om[i]),
            "left_out": ",".join(repr(w) for w in sorted(left_out)),
        },
    }


def write_error(err, path) -> Path:
    """Write the error metric as CSV with columns ``omega,E`` (or netCDF for ``.nc``).

    ``err``: the dataset of :func:`frc_error` or the dict of :func:`frc_error_table`; or the dict
    of :func:`frc_amplitude_error_table`, written with the columns ``omega,E,A_ref,A_other``.
    """
    path = Path(path)
    amplitude = not _is_dataset(err) and "A_ref" in err
    extra = ("A_ref", "A_other") if amplitude else ("u_ref", "u_other")
    if path.suffix.lower() == ".nc":
        if not _is_dataset(err):
            import xarray as xr

            err = xr.Dataset(
                {k: (("omega",), err[k]) for k in ("E",) + extra},
                coords={"omega": err["omega"]},
                attrs=err["attrs"],
            )
        atomic_write(path, lambda tmp: err.to_netcdf(tmp, engine="h5netcdf"), needs_bytes=int(err.nbytes))
        return path
    if path.suffix.lower() != ".csv":
        raise ParameterError(f"error output file must end in .csv or .nc, got {path.name!r}")
    if amplitude:
        lines = ["omega,E,A_ref,A_other"] + [
            f"{_fmt(w)},{_fmt(e)},{_fmt(u)},{_fmt(v)}"
            for w, e, u, v in zip(*(np.asarray(err[k]) for k in ("omega", "E", "A_ref", "A_other")))
        ]
    else:
        lines = ["omega,E"] + [f"{_fmt(w)},{_fmt(e)}" for w, e in zip(np.asarray(err["omega"]), np.asarray(err["E"]))]
    _write_text(path, lines)
    return path
