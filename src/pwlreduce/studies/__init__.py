"""Parameter studies: FRC errors of reduced models over a grid of parameters, locally or on Dask.

A study evaluates, at every point of a grid of model parameters, the frequency-response curve
(FRC) of the full model and of each chosen reduced model with :func:`pwlreduce.frc` sweeps, and
their errors E(Ω) = (u(Ω) − ũ(Ω)) / u(Ω) (Eq. 60; u the amplitude of one output, by default the
model's first state).  The reduced models are named as ``pwlreduce frc --variant`` names them: a
variant, ``near-field`` (chosen at each point from runs of the ROM), or rules per fast variable
``min/max`` (``min,max`` on the command line; region labels such as ``+-`` with several
elements).  The result is one :class:`xarray.Dataset`:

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
Each grid point is evaluated by :func:`evaluate_point`, a plain top-level function; the local
pool's workers are started once per study with the kernel loaded, take the points in small
chunks and die with the study process (:mod:`pwlreduce.studies.runners`).  A point that
raises is recorded with ``status="failed"`` and its message; a worker that dies is recorded the
same way; neither stops the study.  The output file is rewritten (temp file + rename) at most every
``checkpoint`` seconds and at the end or an interruption (Ctrl-C, SIGTERM), and a study with the
same definition resumes from it: points already ``"ok"`` in the file are skipped, failed ones are
retried.  Bad definitions, outputs and schedulers are refused before any point runs.

Workers run with one OpenBLAS thread each (``blas_threads``): the models' matrices are small and
the parallelism is across points.

netCDF is written with h5netcdf when h5py is installed, else as netCDF-3 with scipy; a path
ending in ``.zarr`` is written as zarr (needs the ``zarr`` package).
"""

from __future__ import annotations

from .plots import plot_error_map
from .point import STATUS_FAILED, STATUS_OK, STATUS_PENDING, PointResult, evaluate_point
from .run import SchedulerLostError, StudyTerminated, run_study
from .spec import GridAxis, StudySpec, parse_grid, parse_range
from .store import open_study, write_dataset

__all__ = [
    "GridAxis",
    "StudySpec",
    "PointResult",
    "parse_grid",
    "parse_range",
    "evaluate_point",
    "run_study",
    "StudyTerminated",
    "SchedulerLostError",
    "open_study",
    "write_dataset",
    "plot_error_map",
    "STATUS_OK",
    "STATUS_FAILED",
    "STATUS_PENDING",
]
