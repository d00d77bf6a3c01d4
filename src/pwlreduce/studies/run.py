"""Running a study: :func:`run_study`."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._util import ProgressBar, output_lock, remove_stale_temporaries
from ..errors import ParameterError, PwlReduceError
from .point import STATUS_OK, PointResult
from .runners import _DaskRunner, _PoolRunner, _SerialRunner
from .spec import StudySpec
from .store import _Store, check_output, open_existing, write_dataset


class StudyTerminated(KeyboardInterrupt):
    """A study stopped by SIGTERM (after its finished points were written)."""


class SchedulerLostError(PwlReduceError):
    """The Dask scheduler went away during a study (after the finished points were written).

    Attributes
    ----------
    n_lost : int
        The points not computed (a resume computes them: they are not model failures).
    """

    def __init__(self, message: str, n_lost: int):
        super().__init__(message)
        self.n_lost = n_lost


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
        Seconds between rewrites of ``out`` (0: after every point; ``inf``: only at the end).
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
        If ``out`` holds a different study, or for bad arguments (``workers`` and ``dask`` together).
    KeyboardInterrupt
        Re-raised after the finished points are written.
    StudyTerminated
        The same for SIGTERM (what ``timeout`` and batch schedulers send): while a study runs in
        the main thread of a process that left SIGTERM at its default, SIGTERM interrupts it like
        Ctrl-C.  Killed outright (``kill -9``), a study loses the points since its last checkpoint
        and its workers die with it; a temporary file it leaves is removed by the next run.

    Notes
    -----
    Everything that would make the study fail as a whole is checked before any point runs: the
    definition against the model (:meth:`StudySpec.check`), ``out`` (suffix ``.nc`` or
    ``.zarr``, a writable directory, an existing file must be this study — or any pwlreduce study
    with ``resume=False``; another file is never touched), the Dask scheduler (reached within a
    few seconds).  An output file is written only once points run.
    """
    if not isinstance(spec, StudySpec):
        raise ParameterError("run_study: argument 'spec' must be a StudySpec")
    if workers is not None and dask is not None:
        raise ParameterError(
            "run_study: give either 'workers' (a local pool) or 'dask' (a scheduler, whose workers run the points), "
            "not both"
        )
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ParameterError(f"run_study: argument 'workers' must be an integer ≥ 1, got {workers!r}")
    try:
        checkpoint = float(checkpoint)
    except (TypeError, ValueError):
        checkpoint = math.nan
    if not checkpoint >= 0:
        raise ParameterError(f"run_study: argument 'checkpoint' must be a number of seconds ≥ 0, got {checkpoint!r}")
    spec.check()
    store = _Store(spec)
    path = Path(out) if out is not None else None
    locks = contextlib.ExitStack()
    if path is not None:
        check_output(path)
        locks.enter_context(output_lock(path, "study output"))  # (a second study on it is refused)
    try:
        return _run(spec, store, path, resume, workers, checkpoint, dask, progress, on_point, blas_threads)
    finally:
        locks.close()


def _run(spec, store, path, resume, workers, checkpoint, dask, progress, on_point, blas_threads):
    """:func:`run_study` once the arguments are checked and the output is locked."""
    if path is not None:
        remove_stale_temporaries(path)
        if path.exists():
            old = open_existing(spec, path, same_study=resume)
            if resume:
                store.load(old, path)
    done = store.done()
    todo = [idx for idx in spec.indices() if tuple(idx) not in done]
    started = time.perf_counter()
    attrs: dict = {"n_resumed": len(done)} if done else {}

    interrupts = _Interrupts()

    def save():
        if path is not None:
            attrs["wall_time_s"] = time.perf_counter() - started
            with interrupts.writing():
                write_dataset(store.dataset(attrs), path)

    if not todo:
        save()
        return store.dataset(attrs)
    runner: _DaskRunner | _SerialRunner | _PoolRunner
    if dask is not None:
        runner = _DaskRunner(spec, todo, dask, blas_threads)
        attrs["executor"] = (
            f"dask {dask if isinstance(dask, str) else getattr(getattr(dask, 'scheduler', None), 'address', 'client')}"
        )
    elif workers == 1 or len(todo) == 1:
        runner = _SerialRunner(spec, todo, blas_threads)
        attrs["executor"] = "serial"
    else:
        n = min(workers, len(todo))
        runner = _PoolRunner(spec, todo, n, blas_threads)
        attrs["executor"] = f"process pool ({n} workers)"
    with interrupts:
        try:
            runner.start()  # a scheduler that cannot be reached fails here: no file written
        except BaseException:
            runner.close(interrupted=True)
            raise
        import xarray  # noqa: F401 - needed for the dataset; loaded while the workers warm up

        last = time.perf_counter()
        n_failed = 0
        finished = False
        try:
            with ProgressBar(
                spec.n_points,
                "",
                progress,
                prefix="study",
                fields={"failed": 0},
                remaining=True,
                transient=False,
                completed=len(done),
            ) as bar:
                for result in runner:
                    store.put(result)
                    n_failed += result.status != STATUS_OK
                    bar.advance(1, failed=n_failed)
                    if on_point is not None:
                        on_point(result)
                    if path is not None and time.perf_counter() - last >= checkpoint:
                        save()
                        last = time.perf_counter()
            finished = True
        finally:
            runner.close(interrupted=not finished)
            save()
    lost = getattr(runner, "lost", [])
    if lost:
        where = f"the finished points are in {path}: run the same command to resume" if path else "run it again"
        raise SchedulerLostError(
            f"lost the Dask scheduler ({attrs['executor']}) during the study: {len(lost)} of {spec.n_points} points "
            f"were not computed; {where}",
            len(lost),
        )
    return store.dataset(attrs)


class _Interrupts:
    """While active in the main thread: SIGTERM (if at its default) raises :class:`StudyTerminated`
    like Ctrl-C raises KeyboardInterrupt, and both wait until a file being written is complete
    (:meth:`writing`), so an interrupted write never leaves a broken temporary file behind."""

    def __init__(self):
        self.previous: dict = {}
        self.pending: BaseException | None = None
        self.depth = 0

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig, default, exc in ((signal.SIGTERM, signal.SIG_DFL, StudyTerminated),
                                      (signal.SIGINT, signal.default_int_handler, KeyboardInterrupt)):  # fmt: skip
                if signal.getsignal(sig) == default:
                    self.previous[sig] = signal.signal(sig, self._handler(exc))
        return self

    def _handler(self, exc_type):
        def handle(signum, frame):
            exc = exc_type("terminated (SIGTERM)" if exc_type is StudyTerminated else "")
            if self.depth:
                self.pending = self.pending or exc
                return
            raise exc

        return handle

    @contextlib.contextmanager
    def writing(self):
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
        if self.pending is not None and not self.depth:
            exc, self.pending = self.pending, None
            raise exc

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False
