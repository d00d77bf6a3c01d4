"""Where the points run: in this process, on a local process pool, or on a Dask scheduler."""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Iterator

from ..errors import ParameterError
from .point import PointResult, _describe_exception, _failed, evaluate_point
from .spec import StudySpec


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
