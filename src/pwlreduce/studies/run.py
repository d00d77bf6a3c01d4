"""Running a study: :func:`run_study`."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable

import numpy as np

from .._util import ProgressBar
from ..errors import ParameterError
from .point import STATUS_OK, PointResult
from .runners import _DaskRunner, _PoolRunner, _SerialRunner
from .spec import StudySpec
from .store import _check_resumable, _Store, open_study, write_dataset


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
