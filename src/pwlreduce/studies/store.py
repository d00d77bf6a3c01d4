"""The study's arrays in memory and on disk: the dataset, atomic writes, resume checks."""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shutil
import sys
import warnings
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._util import atomic_write
from ..errors import OutputWarning, ParameterError
from .point import STATUS_FAILED, STATUS_OK, STATUS_PENDING, PointResult
from .spec import StudySpec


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

    def checksums(self) -> np.ndarray:
        """Per point a CRC-32 of its stored numbers and status (−1: not run), shape ``spec.shape``.

        Written with every checkpoint and verified on resume, so that a point whose bytes changed
        in the file (a damaged disk, an edit) is never taken as done."""
        out = np.full(self.spec.shape, -1, dtype=np.int64)
        for i in zip(*np.nonzero(self.status != STATUS_PENDING)):
            parts = [np.ascontiguousarray(a[i], dtype=np.float64).tobytes() for a in self._numbers]
            out[i] = zlib.crc32(b"".join(parts) + str(self.status[i]).encode())
        return out

    @property
    def _numbers(self) -> tuple[np.ndarray, ...]:
        return (self.u_full, self.u_rom, self.time_full, self.time_rom, self.period_full, self.period_rom)

    def load(self, ds, path=None) -> None:
        """Take the points of a study file; its points whose checksum fails are refused.

        Raises
        ------
        ParameterError
            Naming the points whose stored numbers do not match their checksum (a file written
            before checksums were stored is taken as it is).
        """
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
        if "checksum" in ds:
            stored = np.asarray(ds["checksum"].values, dtype=np.int64)
            bad = np.argwhere((self.status != STATUS_PENDING) & (self.checksums() != stored))
            if len(bad):
                names = [
                    ", ".join(f"{a.dim}={a.values[j]}" for a, j in zip(self.spec.grid, idx)) for idx in bad.tolist()
                ]
                shown = "; ".join(names[:5]) + (f"; and {len(names) - 5} more" if len(names) > 5 else "")
                raise ParameterError(
                    f"{path or 'the study file'} is damaged: {len(bad)} point(s) fail their checksum ({shown}); "
                    "they must be recomputed: start over with --restart (resume=False), or restore the file"
                )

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
        coords: dict[str, tuple] = {a.dim: (a.dim, np.array(a.values), {"long_name": a.name}) for a in spec.grid}
        coords["variant"] = ("variant", np.array(spec.variants, dtype=object))
        coords["omega"] = ("omega", np.array(spec.omega), {"long_name": "forcing frequency Omega"})
        g = dims
        out = spec.output
        data = {
            "u_full": (g + ("omega",), self.u_full, {"long_name": f"amplitude of {out}, full model"}),
            "u_rom": (g + ("variant", "omega"), self.u_rom, {"long_name": f"amplitude of {out}, reduced model"}),
            "E": (
                g + ("variant", "omega"),
                E,
                {"long_name": "relative amplitude error E(Omega) = (u - u_rom)/u (Eq. 60)"},
            ),
            "max_abs_E": (g + ("variant",), max_abs, {"long_name": "max over Omega of |E(Omega)|"}),
            "time_full": (g, self.time_full, {"long_name": "wall time of the full model's FRC sweep", "units": "s"}),
            "time_rom": (
                g + ("variant",),
                self.time_rom,
                {"long_name": "wall time of the reduced model's FRC sweep", "units": "s"},
            ),
            "period_full": (
                g + ("omega",),
                self.period_full,
                {"long_name": "detected response period in forcing periods (0: none), full model"},
            ),
            "period_rom": (
                g + ("variant", "omega"),
                self.period_rom,
                {"long_name": "detected response period in forcing periods (0: none), reduced model"},
            ),
            "status": (g, self.status.astype(str).astype(object), {"long_name": "ok, failed, or empty (not run)"}),
            "error": (g, self.error.astype(str).astype(object), {"long_name": "error message of a failed point"}),
            "warning": (g, self.warning.astype(str).astype(object), {"long_name": "warnings raised at the point"}),
            "checksum": (g, self.checksums(), {"long_name": "CRC-32 of the point's numbers and status (-1: not run)"}),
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
    return path.suffix.lower() == ".zarr"


def _check_zarr(path: Path) -> None:
    """A ``.zarr`` output needs the zarr package (checked before any point runs)."""
    if _is_zarr(path) and importlib.util.find_spec("zarr") is None:
        raise ParameterError(
            f"study output {str(path)!r}: zarr output needs the 'zarr' package (pip install zarr); or give a .nc path"
        )


#: output suffixes of a study: netCDF or zarr
SUFFIXES = (".nc", ".zarr")


@contextlib.contextmanager
def _no_distributed_probe():
    """xarray's netCDF writer asks dask whether a distributed Client is active, importing
    ``distributed`` (~0.3 s) in a study that never uses it.  Unless it is already loaded, make
    ``import distributed`` fail (xarray then takes "no Client") for the duration of the write;
    when it is loaded, the write does not go through its Client.
    (dask itself is imported by xarray whenever it is installed; nothing here changes that.)"""
    if "distributed" in sys.modules:
        # loaded (a study on a Dask scheduler): the numpy-backed dataset is written here, with a
        # local lock, not through the Client (a scheduler that went away would fail the write)
        import dask

        with dask.config.set(scheduler="synchronous"):
            yield
        return
    sys.modules["distributed"] = None  # type: ignore[assignment, unused-ignore]  # `import distributed` raises ImportError
    try:
        yield
    finally:
        if sys.modules.get("distributed", 0) is None:
            del sys.modules["distributed"]


def _temporary(path: Path, kind: str = "tmp", pid: int | None = None) -> Path:
    return path.with_name(f".{path.name}.{kind}-{os.getpid() if pid is None else pid}")


def check_output(path: Path) -> None:
    """Before any point runs: ``path`` has a study suffix and its directory can take a file.

    Raises
    ------
    ParameterError
        For another suffix, a ``.zarr`` path without the zarr package, or a directory that cannot
        be created or written.
    """
    if path.suffix.lower() not in SUFFIXES:
        raise ParameterError(
            f"study output {str(path)!r}: a study is written as netCDF (.nc) or zarr (.zarr), "
            f"not {path.suffix or 'a file without suffix'}; give a .nc path"
        )
    _check_zarr(path)
    if path.exists() and not _is_zarr(path) and not path.is_file():
        raise ParameterError(f"study output {str(path)!r} exists and is not a file")
    probe = _temporary(path, "probe")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ParameterError(f"study output {str(path)!r} cannot be written: {exc.strerror or exc}") from None


def open_existing(spec: StudySpec, path: Path, same_study: bool = True):
    """The study in the existing file ``path``, checked without changing the file.

    Parameters
    ----------
    same_study : bool
        Require the file to hold ``spec`` (to resume it); False: any pwlreduce study (to
        overwrite it).

    Raises
    ------
    ParameterError
        If the file is not a pwlreduce study, or (``same_study``) holds a different study.
    """
    try:
        ds = open_study(path)
    except Exception:  # noqa: BLE001 - any reader error means "not a study we wrote"
        ds = None
    if ds is None and not same_study and _is_damaged_netcdf(path):
        warnings.warn(
            f"{path} cannot be read (a truncated or damaged netCDF file, such as a study killed while "
            "writing it); --restart overwrites it",
            OutputWarning,
            stacklevel=2,
        )
        return None
    if ds is None or not ds.attrs.get("study"):
        raise ParameterError(
            f"{path} exists and is not a pwlreduce study; it was left untouched: choose another output file"
        )
    if same_study:
        _check_resumable(spec, ds, path)
    return ds


def _is_damaged_netcdf(path: Path) -> bool:
    """A regular ``.nc`` file that starts like netCDF-4/HDF5 or netCDF-3 (and could not be read)."""
    if _is_zarr(path) or not path.is_file():
        return False
    with open(path, "rb") as fh:
        head = fh.read(8)
    return head.startswith((b"\x89HDF\r\n\x1a\n", b"CDF\x01", b"CDF\x02"))


def write_dataset(ds, path: str | os.PathLike) -> None:
    """Write a dataset atomically: to a temporary file beside ``path``, then rename.

    ``.zarr`` paths are written as zarr (a directory), anything else as netCDF (h5netcdf with
    h5py, else netCDF-3 with scipy).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if _is_zarr(path):
        _check_zarr(path)
        tmp = _temporary(path)
        if tmp.exists():
            shutil.rmtree(tmp)
        ds.to_zarr(tmp, mode="w")
        old = _temporary(path, "old")
        if path.exists():
            os.replace(path, old)
        os.replace(tmp, path)
        if old.exists():
            shutil.rmtree(old)
        return
    engine = _netcdf_engine()
    with _no_distributed_probe():  # (the previous checkpoint stays until the new one is complete)
        atomic_write(path, lambda name: ds.to_netcdf(name, engine=engine), needs_bytes=int(ds.nbytes))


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
