"""Parameter studies: FRC errors of reduced models over a grid of parameters, locally or on Dask.

A study evaluates, at every point of a grid of model parameters, the frequency-response curve
(FRC) of the full model and of each chosen reduced model with :func:`pwlreduce.frc` sweeps, and
their errors E(Ω) = (u(Ω) − ũ(Ω)) / u(Ω) (Eq. 60; u the amplitude of one output, ``x1`` by
default).  The result is one :class:`xarray.Dataset`:

==================  ===================================  =============================================
variable            dims                                 meaning
==================  ===================================  =============================================
``u_full``          (grid..., omega)                     amplitude of the full model
``u_rom``           (grid..., variant, omega)            amplitude of each reduced model
``E``               (grid..., variant, omega)            E(Ω) of Eq. (60)
``max_abs_E``       (grid..., variant)                   max over Ω of \\|E\\|
``time_full``       (grid...)                            seconds of the full model's sweep
``time_rom``        (grid..., variant)                   seconds of each reduced model's sweep
``period_full``     (grid..., omega)                     detected response period (0: none), full
``period_rom``      (grid..., variant, omega)            the same for each reduced model
``status``          (grid...)                            ``"ok"``, ``"failed"`` or ``""`` (not run)
``error``           (grid...)                            the error message of a failed point
``warning``         (grid...)                            warnings raised at the point (e.g. large ε)
==================  ===================================  =============================================

A grid axis is a model parameter, ``eps``, or a ratio ``A/B`` (the axis value times B gives A:
``c_minus/c_plus=1:10:10`` sweeps c⁻ = r c⁺ with c⁺ fixed), stored under the netCDF-safe name
``A_over_B``.  The study's definition is kept in the dataset's ``study`` attribute (JSON).

Running (:func:`run_study`): locally on a :class:`concurrent.futures.ProcessPoolExecutor`
(``workers`` processes, default the number of cores; ``workers=1`` runs in this process), or on an
existing Dask distributed scheduler (``dask="tcp://host:port"`` or a ``distributed.Client``).
Each grid point is one task, :func:`evaluate_point`, a plain top-level function.  A point that
raises is recorded with ``status="failed"`` and its message; a worker that dies is recorded the
same way; neither stops the study.  The output file is rewritten (temp file + rename) at most every
``checkpoint`` seconds and at the end or an interruption, and a study with the same definition
resumes from it: points already ``"ok"`` in the file are skipped, failed ones are retried.

Workers run with one OpenBLAS thread each (``blas_threads``): the models' matrices are small and
the parallelism is across points.

netCDF is written with h5netcdf when h5py is installed, else as netCDF-3 with scipy; a path
ending in ``.zarr`` is written as zarr (needs the ``zarr`` package).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import re
import shutil
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from .._util import ProgressBar, count_range, step_range
from ..errors import ParameterError

__all__ = [
    "GridAxis",
    "StudySpec",
    "PointResult",
    "parse_grid",
    "parse_range",
    "evaluate_point",
    "run_study",
    "open_study",
    "write_dataset",
    "plot_error_map",
    "STATUS_OK",
    "STATUS_FAILED",
    "STATUS_PENDING",
]

STATUS_OK = "ok"
STATUS_FAILED = "failed"
STATUS_PENDING = ""

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_EPS_NAMES = ("eps", "epsilon")


# -- grid and ranges -------------------------------------------------------------------------------
@dataclass(frozen=True)
class GridAxis:
    """One axis of a study grid.

    Attributes
    ----------
    name : str
        A model parameter, ``"eps"``, or a ratio ``"A/B"`` (A = value · B).
    values : tuple of float
    """

    name: str
    values: tuple[float, ...]

    def __post_init__(self):
        name = str(self.name).strip()
        parts = name.split("/")
        if len(parts) > 2 or not all(_NAME.match(p) for p in parts):
            raise ParameterError(
                f"grid: axis name must be a parameter name, 'eps' or a ratio 'A/B' of parameter names, got {self.name!r}"
            )
        if len(parts) == 2 and (parts[0] in _EPS_NAMES or parts[1] in _EPS_NAMES or parts[0] == parts[1]):
            raise ParameterError(f"grid: ratio axis {self.name!r} must relate two different model parameters (not eps)")
        if parts[0] == "epsilon":
            name = "eps"
        vals = tuple(float(v) for v in np.asarray(self.values, dtype=float).reshape(-1))
        if not vals:
            raise ParameterError(f"grid: axis {name!r} has no values")
        if not all(math.isfinite(v) for v in vals):
            raise ParameterError(f"grid: axis {name!r} has non-finite values")
        if len(set(vals)) != len(vals):
            raise ParameterError(f"grid: axis {name!r} has repeated values")
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "values", vals)

    @property
    def is_ratio(self) -> bool:
        return "/" in self.name

    @property
    def dim(self) -> str:
        """The dimension name in the dataset (``A_over_B`` for a ratio)."""
        return self.name.replace("/", "_over_")

    @property
    def target(self) -> str:
        """The parameter this axis sets."""
        return self.name.split("/")[0]


def parse_grid(text: str) -> GridAxis:
    """``NAME=START:STOP:COUNT`` (``COUNT`` equally spaced values, both ends included), or
    ``NAME=V1,V2,...`` (the listed values), or ``NAME=V`` (one value)."""
    name, sep, rng = str(text).partition("=")
    if not sep or not name.strip() or not rng.strip():
        raise ParameterError(f"grid: expected NAME=START:STOP:COUNT, got {text!r}")
    if ":" in rng and len(rng.split(":")) != 3:
        raise ParameterError(f"grid: expected NAME=START:STOP:COUNT, got {text!r}")
    return GridAxis(name.strip(), tuple(count_range(rng, f"grid {name.strip()!r}")))


def parse_range(text: str) -> np.ndarray:
    """``START:STOP:STEP`` → START, START + STEP, … up to STOP (included when it lies on the
    grid); a single number gives one value; ``V1,V2,...`` the listed values (all > 0).

    The frequency-grid parser of ``pwlreduce frc`` (:func:`pwlreduce._util.step_range`).

    Returns
    -------
    ndarray, shape (n_omega,)
    """
    return step_range(text, "omega", allow_list=True, down_hint=False)


# -- the study definition -------------------------------------------------------------------------------
def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    return value


@dataclass(frozen=True)
class StudySpec:
    """What a study computes.

    Parameters
    ----------
    grid : sequence of GridAxis
        At least one axis; the study runs on their Cartesian product.
    omega : sequence of float
        Forcing frequencies of every FRC sweep (stored sorted; the sweep visits them upwards, or
        downwards with ``sweep={"direction": "down"}``).
    variants : sequence of str
        Reduced models (:func:`pwlreduce.reduce.build_model` variants: ``"min"``, ``"max"``,
        ``"auto"``, ``"critical"``, ``"discontinuous"``; ``"min/max/..."`` gives one rule per fast
        state).  The full model is always computed.
    model : str, optional
        A registered model (:data:`pwlreduce.models.MODELS`) …
    system_file : str, optional
        … or a TOML system file (exactly one of the two).
    fixed : mapping, optional
        Parameter values held fixed (``--set``); the grid overrides them.
    eps : float, optional
        ε unless the grid sweeps it; default the model's (or the file's).
    order : int or "exact"
        Order of the slow half-manifolds.
    output : str
        Output whose amplitude enters E(Ω) (default ``"x1"``).
    sweep : mapping, optional
        Options of the FRC sweep, :class:`pwlreduce.frc.SweepOptions`: ``periods`` (60),
        ``record`` (4), ``direction`` (``"up"``), ``period_rtol``.
    """

    grid: tuple[GridAxis, ...]
    omega: tuple[float, ...]
    variants: tuple[str, ...] = ("min",)
    model: str | None = None
    system_file: str | None = None
    fixed: Mapping[str, Any] = field(default_factory=dict)
    eps: float | None = None
    order: int | str = 1
    output: str = "x1"
    sweep: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        grid = tuple(a if isinstance(a, GridAxis) else parse_grid(a) for a in self.grid)
        if not grid:
            raise ParameterError("study: give at least one grid axis (--grid NAME=START:STOP:COUNT)")
        dims = [a.dim for a in grid]
        targets = [a.target for a in grid]
        if len(set(dims)) != len(dims) or len(set(targets)) != len(targets):
            raise ParameterError(f"study: each parameter may be swept by one grid axis only, got {', '.join(a.name for a in grid)}")
        omega = tuple(float(w) for w in np.unique(np.asarray(self.omega, dtype=float).reshape(-1)))
        if not omega or any(not (w > 0 and math.isfinite(w)) for w in omega):
            raise ParameterError("study: 'omega' must be a non-empty list of finite frequencies > 0")
        variants = tuple(str(v) for v in ([self.variants] if isinstance(self.variants, str) else self.variants))
        if not variants:
            raise ParameterError("study: give at least one reduced-model variant (--variant V)")
        if "full" in variants:
            raise ParameterError("study: 'full' is always computed; list only reduced-model variants")
        if len(set(variants)) != len(variants):
            raise ParameterError(f"study: repeated variant in {list(variants)}")
        if (self.model is None) == (self.system_file is None):
            raise ParameterError("study: give either a model name or a system file, not both or neither")
        fixed = {str(k): _jsonable(v) for k, v in dict(self.fixed).items()}
        for key in fixed:
            if key in _EPS_NAMES:
                raise ParameterError(f"study: ε is not a model parameter ('{key}' in fixed values); give it as 'eps'")
        if self.eps is not None and not (float(self.eps) > 0):
            raise ParameterError(f"study: 'eps' must be > 0, got {self.eps!r}")
        from ..manifolds import parse_order

        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "variants", variants)
        object.__setattr__(self, "fixed", fixed)
        object.__setattr__(self, "order", parse_order(self.order))
        object.__setattr__(self, "eps", None if self.eps is None else float(self.eps))
        object.__setattr__(self, "output", str(self.output))
        object.__setattr__(self, "sweep", {str(k): _jsonable(v) for k, v in dict(self.sweep).items()})
        _sweep_options(self.sweep)  # validates the options
        if self.model is not None:
            from ..catalog import get_model

            get_model(self.model)  # validates the name

    # -- shapes --------------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.grid)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(a.dim for a in self.grid)

    def indices(self) -> Iterator[tuple[int, ...]]:
        """Every grid index, C order."""
        return iter(np.ndindex(*self.shape))

    def point(self, index: Sequence[int]) -> dict[str, float]:
        """Axis name → value at a grid index."""
        return {a.name: a.values[i] for a, i in zip(self.grid, index)}

    # -- the system at one point ---------------------------------------------------------------------
    def _source(self):
        from ..catalog import system_builder

        return system_builder(self.model, self.system_file)

    def system_at(self, index: Sequence[int]):
        """The numeric :class:`~pwlreduce.system.CPWLSystem` at a grid index."""
        default_eps, build = self._source()
        point = self.point(index)
        eps = point.get("eps", self.eps if self.eps is not None else default_eps)
        if eps is None:
            raise ParameterError("study: the system file sets no 'eps': give eps (--eps E) or a grid over eps")
        values = dict(self.fixed)
        values.update({name: v for name, v in point.items() if name != "eps" and "/" not in name})
        ratios = [(name, v) for name, v in point.items() if "/" in name]
        if ratios:
            base = build(eps, values).params  # every parameter's value, defaults included
            for name, r in ratios:
                a, b = name.split("/")
                if a not in base or b not in base:
                    missing = a if a not in base else b
                    raise ParameterError(
                        f"study: grid axis {name!r}: {missing!r} is not a parameter of the model "
                        f"(parameters: {', '.join(base)})"
                    )
                values[a] = r * float(values.get(b, base[b]))
        return build(eps, values)

    def check(self) -> None:
        """Fail early on what would make every point fail: unknown fixed parameters or grid names,
        an output the model does not have.  (Values are only checked point by point.)"""
        default_eps, build = self._source()
        eps = self.eps if self.eps is not None else default_eps
        if eps is None and "eps" not in [a.name for a in self.grid]:
            raise ParameterError("study: the system file sets no 'eps': give eps (--eps E) or a grid over eps")
        base = build(eps if eps is not None else self.grid[[a.name for a in self.grid].index("eps")].values[0], dict(self.fixed))
        for axis in self.grid:
            for name in axis.name.split("/"):
                if name != "eps" and name not in base.params:
                    raise ParameterError(
                        f"study: grid axis {axis.name!r}: {name!r} is not a parameter of the model "
                        f"(parameters: {', '.join(base.params)})"
                    )
        if self.output not in base.state_names:
            raise ParameterError(f"study: output {self.output!r} is not a state of the model ({', '.join(base.state_names)})")

    # -- JSON -----------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {
            "grid": [{"name": a.name, "values": list(a.values)} for a in self.grid],
            "omega": list(self.omega),
            "variants": list(self.variants),
            "model": self.model,
            "system_file": self.system_file,
            "fixed": dict(self.fixed),
            "eps": self.eps,
            "order": self.order,
            "output": self.output,
            "sweep": dict(self.sweep),
        }
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), ensure_ascii=False, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "StudySpec":
        d = json.loads(text)
        d["grid"] = tuple(GridAxis(a["name"], tuple(a["values"])) for a in d["grid"])
        return cls(**d)


# -- one grid point -------------------------------------------------------------------------------------
@dataclass
class PointResult:
    """What :func:`evaluate_point` returns for one grid point (arrays NaN where not computed)."""

    index: tuple[int, ...]
    status: str
    error: str
    u_full: np.ndarray  # (n_omega,)
    u_rom: np.ndarray  # (n_variant, n_omega)
    time_full: float
    time_rom: np.ndarray  # (n_variant,)
    period_full: np.ndarray | None = None  # (n_omega,)
    period_rom: np.ndarray | None = None  # (n_variant, n_omega)
    worker: str = ""
    warning: str = ""

    def __post_init__(self):
        if self.period_full is None:
            self.period_full = np.full(np.shape(self.u_full), np.nan)
        if self.period_rom is None:
            self.period_rom = np.full(np.shape(self.u_rom), np.nan)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _describe_exception(exc: BaseException) -> str:
    msg = _one_line(str(exc)) or "(no message)"
    return f"{type(exc).__name__}: {msg}"


def _variant_arg(variant: str):
    return tuple(variant.split("/")) if "/" in variant else variant


#: keys of ``StudySpec.sweep`` that go to :class:`pwlreduce.frc.SweepOptions`
SWEEP_KEYS = ("periods", "record", "direction", "period_rtol")


def _sweep_options(options: Mapping[str, Any]):
    from ..frc import SweepOptions

    unknown = [k for k in options if k not in SWEEP_KEYS]
    if unknown:
        raise ParameterError(f"study: unknown sweep option(s) {', '.join(map(repr, unknown))}; valid: {', '.join(SWEEP_KEYS)}")
    return SweepOptions(**dict(options))


def _sweep_amplitudes(model, omega: np.ndarray, output: str, options: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """u(Ω) — the maximum of ``output`` over the recorded window — and the detected period at each
    Ω of one brute-force FRC sweep (:func:`pwlreduce.frc.sweep`), in the order of ``omega``."""
    from ..frc import sweep

    res = sweep(model, omega, _sweep_options(options), progress=False)
    if output not in res.output_names:
        raise ParameterError(f"study: output {output!r} is not an output of the model ({', '.join(res.output_names)})")
    col = res.output_names.index(output)
    order = {float(w): i for i, w in enumerate(res.omega)}
    rows = [order[float(w)] for w in omega]
    return np.asarray(res.maxima[rows, col], dtype=float), np.asarray(res.period[rows], dtype=float)


def evaluate_point(spec: StudySpec, index: Sequence[int]) -> PointResult:
    """FRCs of the full model and every variant at one grid point, and never an exception.

    Any error (building the system, a reduced model, a sweep) is caught: the point gets
    ``status="failed"`` and the message names the model that failed; what was computed is kept.
    Warnings (e.g. a large ε) are collected into ``warning`` instead of being printed by workers.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = _evaluate_point(spec, index)
    seen = []
    for w in caught:
        text = f"{w.category.__name__}: {_one_line(w.message)}"
        if text not in seen:
            seen.append(text)
    r.warning = "; ".join(seen)
    return r


def _evaluate_point(spec: StudySpec, index: Sequence[int]) -> PointResult:
    index = tuple(int(i) for i in index)
    r = _failed(spec, index, "")
    r.worker = f"{os.uname().nodename}:{os.getpid()}"
    errors: list[str] = []
    omega = np.asarray(spec.omega)
    try:
        from ..reduce import build_model

        system = spec.system_at(index)
    except Exception as exc:  # noqa: BLE001 - recorded, never fatal
        r.error = f"system: {_describe_exception(exc)}"
        return r
    try:
        t0 = time.perf_counter()
        r.u_full[:], r.period_full[:] = _sweep_amplitudes(build_model(system, "full"), omega, spec.output, spec.sweep)
        r.time_full = time.perf_counter() - t0
    except Exception as exc:  # noqa: BLE001
        errors.append(f"full: {_describe_exception(exc)}")
    for v, variant in enumerate(spec.variants):
        try:
            t0 = time.perf_counter()
            model = build_model(system, _variant_arg(variant), spec.order)
            r.u_rom[v], r.period_rom[v] = _sweep_amplitudes(model, omega, spec.output, spec.sweep)
            r.time_rom[v] = time.perf_counter() - t0
        except Exception as exc:  # noqa: BLE001
            errors.append(f"{variant}: {_describe_exception(exc)}")
    r.status = STATUS_FAILED if errors else STATUS_OK
    r.error = "; ".join(errors)
    return r


def _failed(spec: StudySpec, index, message: str) -> PointResult:
    n_om, n_var = len(spec.omega), len(spec.variants)
    return PointResult(
        tuple(index), STATUS_FAILED, message, np.full(n_om, np.nan), np.full((n_var, n_om), np.nan), math.nan, np.full(n_var, np.nan)
    )


# -- the dataset ------------------------------------------------------------------------------------------
class _Store:
    """The study's arrays in memory, convertible to an xarray.Dataset."""

    def __init__(self, spec: StudySpec):
        self.spec = spec
        shp, n_var, n_om = spec.shape, len(spec.variants), len(spec.omega)
        self.u_full = np.full(shp + (n_om,), np.nan)
        self.u_rom = np.full(shp + (n_var, n_om), np.nan)
        self.time_full = np.full(shp, np.nan)
        self.time_rom = np.full(shp + (n_var,), np.nan)
        self.period_full = np.full(shp + (n_om,), np.nan)
        self.period_rom = np.full(shp + (n_var, n_om), np.nan)
        self.status = np.full(shp, STATUS_PENDING, dtype=object)
        self.error = np.full(shp, "", dtype=object)
        self.warning = np.full(shp, "", dtype=object)

    def put(self, r: PointResult) -> None:
        i = tuple(r.index)
        self.u_full[i] = r.u_full
        self.u_rom[i] = r.u_rom
        self.time_full[i] = r.time_full
        self.time_rom[i] = r.time_rom
        self.period_full[i] = r.period_full
        self.period_rom[i] = r.period_rom
        self.status[i] = r.status
        self.error[i] = r.error
        self.warning[i] = r.warning

    def load(self, ds) -> None:
        self.u_full[...] = ds["u_full"].values
        self.u_rom[...] = ds["u_rom"].values
        self.time_full[...] = ds["time_full"].values
        self.time_rom[...] = ds["time_rom"].values
        self.period_full[...] = ds["period_full"].values
        self.period_rom[...] = ds["period_rom"].values
        self.status[...] = np.asarray(ds["status"].values, dtype=object)
        self.error[...] = np.asarray(ds["error"].values, dtype=object)
        if "warning" in ds:
            self.warning[...] = np.asarray(ds["warning"].values, dtype=object)
        # a point that was not finished keeps no partial numbers
        for i in zip(*np.nonzero(self.status != STATUS_OK)):
            if self.status[i] not in (STATUS_OK, STATUS_FAILED):
                self.status[i] = STATUS_PENDING

    def done(self) -> set[tuple[int, ...]]:
        return {tuple(int(j) for j in i) for i in zip(*np.nonzero(self.status == STATUS_OK))}

    def dataset(self, attrs: Mapping[str, Any] | None = None):
        import xarray as xr

        from .. import __version__

        spec = self.spec
        dims = spec.dims
        with np.errstate(invalid="ignore", divide="ignore"):
            E = (self.u_full[..., None, :] - self.u_rom) / self.u_full[..., None, :]
            absE = np.abs(E)
            all_nan = np.all(np.isnan(absE), axis=-1)
            max_abs = np.where(all_nan, np.nan, np.nanmax(np.where(np.isnan(absE), -np.inf, absE), axis=-1))
        coords = {a.dim: (a.dim, np.array(a.values), {"long_name": a.name}) for a in spec.grid}
        coords["variant"] = ("variant", np.array(spec.variants, dtype=object))
        coords["omega"] = ("omega", np.array(spec.omega), {"long_name": "forcing frequency Omega"})
        g = dims
        out = spec.output
        data = {
            "u_full": (g + ("omega",), self.u_full, {"long_name": f"amplitude of {out}, full model"}),
            "u_rom": (g + ("variant", "omega"), self.u_rom, {"long_name": f"amplitude of {out}, reduced model"}),
            "E": (g + ("variant", "omega"), E, {"long_name": "relative amplitude error E(Omega) = (u - u_rom)/u (Eq. 60)"}),
            "max_abs_E": (g + ("variant",), max_abs, {"long_name": "max over Omega of |E(Omega)|"}),
            "time_full": (g, self.time_full, {"long_name": "wall time of the full model's FRC sweep", "units": "s"}),
            "time_rom": (g + ("variant",), self.time_rom, {"long_name": "wall time of the reduced model's FRC sweep", "units": "s"}),
            "period_full": (g + ("omega",), self.period_full, {"long_name": "detected response period in forcing periods (0: none), full model"}),
            "period_rom": (g + ("variant", "omega"), self.period_rom, {"long_name": "detected response period in forcing periods (0: none), reduced model"}),
            "status": (g, self.status.astype(str).astype(object), {"long_name": "ok, failed, or empty (not run)"}),
            "error": (g, self.error.astype(str).astype(object), {"long_name": "error message of a failed point"}),
            "warning": (g, self.warning.astype(str).astype(object), {"long_name": "warnings raised at the point"}),
        }
        ds = xr.Dataset(data, coords=coords)
        ds.attrs.update(
            {
                "title": "pwlreduce parameter study",
                "study": spec.to_json(),
                "model": spec.model or "",
                "system_file": spec.system_file or "",
                "output": spec.output,
                "order": str(spec.order),
                "pwlreduce_version": __version__,
                "n_ok": int(np.sum(self.status == STATUS_OK)),
                "n_failed": int(np.sum(self.status == STATUS_FAILED)),
                "n_points": spec.n_points,
            }
        )
        if attrs:
            ds.attrs.update(attrs)
        return ds


def _netcdf_engine() -> str:
    return "h5netcdf" if importlib.util.find_spec("h5py") is not None else "scipy"


def _is_zarr(path: Path) -> bool:
    return path.suffix == ".zarr"


def write_dataset(ds, path: str | os.PathLike) -> None:
    """Write a dataset atomically: to a temporary file beside ``path``, then rename.

    ``.zarr`` paths are written as zarr (a directory), anything else as netCDF (h5netcdf with
    h5py, else netCDF-3 with scipy).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    if _is_zarr(path):
        if importlib.util.find_spec("zarr") is None:
            raise ParameterError(f"writing {path}: zarr output needs the 'zarr' package; use a .nc path instead")
        if tmp.exists():
            shutil.rmtree(tmp)
        ds.to_zarr(tmp, mode="w")
        old = path.with_name(f".{path.name}.old-{os.getpid()}")
        if path.exists():
            os.replace(path, old)
        os.replace(tmp, path)
        if old.exists():
            shutil.rmtree(old)
        return
    try:
        ds.to_netcdf(tmp, engine=_netcdf_engine())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def open_study(path: str | os.PathLike):
    """Load a study's dataset (fully into memory; the file is closed)."""
    import xarray as xr

    path = Path(path)
    if _is_zarr(path):
        return xr.open_zarr(path).load()
    return xr.load_dataset(path)


def _check_resumable(spec: StudySpec, ds, path) -> None:
    text = ds.attrs.get("study")
    if not text:
        raise ParameterError(f"{path} is not a pwlreduce study (no 'study' attribute); choose another output file")
    try:
        old = StudySpec.from_json(text)
    except Exception as exc:  # noqa: BLE001
        raise ParameterError(f"{path}: cannot read its study definition ({exc}); choose another output file") from None
    if old.to_dict() != spec.to_dict():
        a, b = old.to_dict(), spec.to_dict()
        diff = [k for k in a if a[k] != b.get(k)]
        raise ParameterError(
            f"{path} holds a different study (it differs in: {', '.join(diff)}); "
            "choose another output file, or start over (--restart / resume=False) to overwrite it"
        )


# -- runners -------------------------------------------------------------------------------------------------
def _set_worker_blas(n: int | None) -> None:
    """Pool initializer: this worker's OpenBLAS threads."""
    if n is not None:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=n, user_api="blas")


_WORKER_BLAS: int | None = None


def _evaluate_on_worker(spec: StudySpec, index, blas: int | None) -> PointResult:
    """:func:`evaluate_point` on a Dask worker, with its OpenBLAS threads set once per process."""
    global _WORKER_BLAS
    if blas is not None and _WORKER_BLAS != blas:
        _set_worker_blas(blas)
        _WORKER_BLAS = blas
    return evaluate_point(spec, index)


class _SerialRunner:
    """Every point in this process, one after the other."""

    def __init__(self, spec, todo, blas: int | None = None):
        self.spec, self.todo, self.blas = spec, list(todo), blas

    def start(self) -> None:
        pass

    def __iter__(self) -> Iterator[PointResult]:
        from threadpoolctl import threadpool_limits

        for index in self.todo:
            with threadpool_limits(limits=self.blas, user_api="blas"):
                result = evaluate_point(self.spec, index)
            yield result

    def close(self) -> None:
        pass


class _PoolRunner:
    """A local :class:`ProcessPoolExecutor`; all points are submitted by :meth:`start` (before any
    progress-bar thread exists, so the worker processes are forked from a single-threaded parent)."""

    def __init__(self, spec, todo, workers: int, blas: int | None = None):
        self.spec, self.todo, self.workers, self.blas = spec, list(todo), workers, blas
        self.executor = None
        self.futures: dict = {}

    def start(self) -> None:
        self.executor = ProcessPoolExecutor(max_workers=self.workers, initializer=_set_worker_blas, initargs=(self.blas,))
        self.futures = {self.executor.submit(evaluate_point, self.spec, idx): idx for idx in self.todo}

    def __iter__(self) -> Iterator[PointResult]:
        pending = set(self.futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                idx = self.futures[fut]
                try:
                    yield fut.result()
                except Exception as exc:  # noqa: BLE001 - a dead worker process (BrokenProcessPool)
                    yield _failed(self.spec, idx, f"worker: {_describe_exception(exc)}")

    def close(self) -> None:
        if self.executor is not None:
            self.executor.shutdown(wait=False, cancel_futures=True)
            self.executor = None


class _DaskRunner:
    """Submit every point to a Dask distributed scheduler and collect them as they complete."""

    def __init__(self, spec, todo, dask, blas: int | None = None):
        self.spec, self.todo, self.dask, self.blas = spec, list(todo), dask, blas
        self.client = None
        self.own_client = False
        self.futures: list = []

    def start(self) -> None:
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover
            raise ParameterError("--dask needs the 'distributed' package (pip install 'dask[distributed]')") from None
        if isinstance(self.dask, str):
            try:
                self.client = Client(self.dask, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise ParameterError(f"cannot connect to the Dask scheduler at {self.dask}: {exc}") from None
            self.own_client = True
        else:
            self.client = self.dask
        spec_future = self.client.scatter(self.spec, broadcast=True)
        self.futures = [
            self.client.submit(_evaluate_on_worker, spec_future, idx, self.blas, pure=False) for idx in self.todo
        ]

    def __iter__(self) -> Iterator[PointResult]:
        from distributed import as_completed

        index_of = {f.key: idx for f, idx in zip(self.futures, self.todo)}
        for fut in as_completed(self.futures):
            idx = index_of[fut.key]
            try:
                yield fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                yield _failed(self.spec, idx, f"worker: {_describe_exception(exc)}")
            fut.release()

    def close(self) -> None:
        if self.client is not None:
            if self.futures:
                try:
                    self.client.cancel(self.futures)
                except Exception:  # noqa: BLE001
                    pass
            if self.own_client:
                self.client.close()
            self.client = None


def run_study(
    spec: StudySpec,
    out: str | os.PathLike | None = None,
    *,
    workers: int | None = None,
    dask=None,
    progress: bool = True,
    resume: bool = True,
    checkpoint: float = 5.0,
    on_point: Callable[[PointResult], None] | None = None,
    blas_threads: int | None = 1,
):
    """Run a study, writing its dataset to ``out`` as it goes.

    Parameters
    ----------
    spec : StudySpec
    out : path, optional
        netCDF (or ``.zarr``) output; written at most every ``checkpoint`` seconds, at the end and
        when interrupted.  None: keep the result in memory only.
    workers : int, optional
        Local worker processes (default: the number of cores); 1 runs in this process.
    dask : str or distributed.Client, optional
        Address ``tcp://HOST:PORT`` of an existing Dask scheduler (or a connected Client): the
        points are submitted there instead of a local pool.
    progress : bool
        Show a rich progress bar on stderr (on a terminal only).
    resume : bool
        If ``out`` exists and holds the same study, skip its points with status ``"ok"``.  With
        False an existing file is overwritten.
    checkpoint : float
        Seconds between rewrites of ``out`` (0: after every point).
    on_point : callable, optional
        Called with each :class:`PointResult` as it arrives (after it is stored).
    blas_threads : int or None
        OpenBLAS threads of each worker (and of this process while it evaluates points itself;
        restored afterwards).  Default 1: the parallelism comes from the workers, and the models'
        small matrices only lose by BLAS threading.  None leaves BLAS alone.

    Returns
    -------
    xarray.Dataset

    Raises
    ------
    ParameterError
        If ``out`` holds a different study, or for bad arguments.
    KeyboardInterrupt
        Re-raised after the finished points are written.
    """
    if not isinstance(spec, StudySpec):
        raise ParameterError("run_study: argument 'spec' must be a StudySpec")
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ParameterError(f"run_study: argument 'workers' must be an integer ≥ 1, got {workers!r}")
    spec.check()
    store = _Store(spec)
    path = Path(out) if out is not None else None
    if path is not None and path.exists() and resume:
        old = open_study(path)
        _check_resumable(spec, old, path)
        store.load(old)
    done = store.done()
    todo = [idx for idx in spec.indices() if tuple(idx) not in done]
    started = time.perf_counter()
    attrs = {}

    def save():
        if path is not None:
            attrs["wall_time_s"] = time.perf_counter() - started
            write_dataset(store.dataset(attrs), path)

    if not todo:
        save()
        return store.dataset(attrs)
    if dask is not None:
        runner = _DaskRunner(spec, todo, dask, blas_threads)
        attrs["executor"] = f"dask {dask if isinstance(dask, str) else getattr(getattr(dask, 'scheduler', None), 'address', 'client')}"
    elif workers == 1 or len(todo) == 1:
        runner = _SerialRunner(spec, todo, blas_threads)
        attrs["executor"] = "serial"
    else:
        n = min(workers, len(todo))
        runner = _PoolRunner(spec, todo, n, blas_threads)
        attrs["executor"] = f"process pool ({n} workers)"
    last = time.perf_counter()
    n_failed = 0
    try:
        runner.start()
        with ProgressBar(spec.n_points, "", progress, prefix="study", fields={"failed": 0}, remaining=True,
                         transient=False, completed=len(done)) as bar:
            for result in runner:
                store.put(result)
                n_failed += result.status != STATUS_OK
                bar.advance(1, failed=n_failed)
                if on_point is not None:
                    on_point(result)
                if path is not None and time.perf_counter() - last >= checkpoint:
                    save()
                    last = time.perf_counter()
    finally:
        runner.close()
        save()
    return store.dataset(attrs)


# -- plots ------------------------------------------------------------------------------------------------------
def plot_error_map(
    ds, variant: str | None = None, x: str | None = None, y: str | None = None, *, ax=None, log: bool = True,
    vmin: float | None = None, vmax: float | None = None, **kwargs,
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
        by the maximum.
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
    ax.set_title(f"max |E(Ω)|, {variant}")
    ax.figure.colorbar(mesh, ax=ax, label="max |E|")
    return mesh
