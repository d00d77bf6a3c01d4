"""Where the points run: in this process, on a local process pool, or on a Dask scheduler.

The local pool's workers are started once per study (:func:`_init_worker`): each sets its BLAS
threads, ties its life to the study process, keeps the study definition and loads the compiled
kernel (:func:`~pwlreduce.studies.point.warm_engine`); the points then go to them in small chunks.
On Linux the workers are forked after this process has warmed the kernel, so they inherit it and
the imported modules (the kernel is loaded once, not once per worker: half the CPU time on a busy
machine, and a cold numba cache is compiled once).

Workers die with the study process however it ends (also ``kill -9``): on Linux the kernel sends
them SIGKILL when their parent exits (``prctl(PR_SET_PDEATHSIG)``, set in the worker, then checked
against a parent that died before); elsewhere a daemon thread polls the study's pid.  A pipe or a
queue would not do: the forked workers hold copies of both of their ends.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor, wait
from typing import Any
from urllib.parse import urlsplit

from ..errors import ParameterError
from .point import PointResult, _describe_exception, _failed, evaluate_point, warm_engine
from .spec import StudySpec

#: chunks per worker the points are cut into (a point costs 0.1–1 s, a task ~1 ms: small chunks
#: lose nothing and keep the workers evenly busy to the end), and the largest chunk
CHUNKS_PER_WORKER = 16
MAX_CHUNK = 4
#: seconds to reach a Dask scheduler before giving up
DASK_CONNECT_TIMEOUT = 3.0
#: seconds the client may stay disconnected from the scheduler before the points not finished
#: are given up as lost (a resume computes them)
DASK_LOST_AFTER = 10.0

_PR_SET_PDEATHSIG = 1


def _set_worker_blas(n: int | None) -> None:
    """This process's OpenBLAS threads (None: leave them)."""
    if n is not None:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=n, user_api="blas")


def _die_with(pid: int) -> None:
    """End this worker process when the process ``pid`` (its parent, the study) ends."""
    if sys.platform.startswith("linux") and os.getppid() == pid:
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
                if os.getppid() != pid:  # the parent died before the signal was armed
                    os._exit(1)
                return
        except (OSError, AttributeError):  # pragma: no cover - no libc prctl
            pass
    threading.Thread(target=_watch, args=(pid,), name="pwlreduce-parent-watch", daemon=True).start()


def _watch(pid: int) -> None:  # pragma: no cover - the Linux path uses the kernel
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:
            pass
        time.sleep(0.5)


_WORKER_SPEC: StudySpec | None = None


def _init_worker(spec: StudySpec, blas: int | None, parent: int) -> None:
    """Pool initializer: runs once in each worker, before its first chunk."""
    global _WORKER_SPEC
    _die_with(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the study process's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the study's handler, inherited by fork
    _set_worker_blas(blas)
    _WORKER_SPEC = spec
    warm_engine()


def _run_chunk(indices) -> list[PointResult]:
    """One task of the pool: the points of a chunk, on the worker's study."""
    assert _WORKER_SPEC is not None  # set by _init_worker
    return [evaluate_point(_WORKER_SPEC, index) for index in indices]


_WORKER_BLAS: int | None = None


def _evaluate_on_worker(spec: StudySpec, index, blas: int | None) -> PointResult:
    """:func:`evaluate_point` on a Dask worker, with its OpenBLAS threads set once per process."""
    global _WORKER_BLAS
    if blas is not None and _WORKER_BLAS != blas:
        _set_worker_blas(blas)
        _WORKER_BLAS = blas
    return evaluate_point(spec, index)


def chunks(todo: list, workers: int) -> list[list]:
    """``todo`` cut into consecutive chunks: about :data:`CHUNKS_PER_WORKER` per worker, at most
    :data:`MAX_CHUNK` points each."""
    size = max(1, min(MAX_CHUNK, len(todo) // (CHUNKS_PER_WORKER * workers)))
    return [todo[i : i + size] for i in range(0, len(todo), size)]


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

    def close(self, interrupted: bool = False) -> None:
        pass


class _PoolRunner:
    """A local :class:`ProcessPoolExecutor` whose workers are started once for the study; every
    chunk is submitted by :meth:`start` (before any progress-bar thread exists, so the workers
    are forked from a single-threaded parent)."""

    def __init__(self, spec, todo, workers: int, blas: int | None = None):
        self.spec, self.todo, self.workers, self.blas = spec, list(todo), workers, blas
        self.executor: ProcessPoolExecutor | None = None
        self.futures: dict = {}

    def start(self) -> None:
        ctx = multiprocessing.get_context("fork") if sys.platform.startswith("linux") else None
        if ctx is not None:
            warm_engine()  # once here rather than in every worker: forked workers inherit it
        self.executor = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=ctx, initializer=_init_worker,
            initargs=(self.spec, self.blas, os.getpid()),
        )  # fmt: skip
        self.futures = {self.executor.submit(_run_chunk, c): c for c in chunks(self.todo, self.workers)}

    def __iter__(self) -> Iterator[PointResult]:
        pending = set(self.futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    results = fut.result()
                except Exception as exc:  # noqa: BLE001 - a dead worker process (BrokenProcessPool)
                    results = [
                        _failed(self.spec, idx, f"worker: {_describe_exception(exc)}") for idx in self.futures[fut]
                    ]
                yield from results

    def close(self, interrupted: bool = False) -> None:
        """Shut the pool down; after an interruption, end the workers at once (their chunks are lost)."""
        ex, self.executor = self.executor, None
        if ex is None:
            return
        if interrupted and hasattr(ex, "terminate_workers"):  # Python ≥ 3.14
            ex.terminate_workers()
            return
        procs = list((getattr(ex, "_processes", None) or {}).values())  # before shutdown clears it
        ex.shutdown(wait=False, cancel_futures=True)
        if interrupted:
            for proc in procs:
                proc.terminate()


def _probe_scheduler(address: str) -> None:
    """Fail within :data:`DASK_CONNECT_TIMEOUT` s if nothing listens at a tcp:// address."""
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls"):
        return  # another protocol (inproc, ucx, ws): left to distributed
    try:
        port = parts.port
    except ValueError:
        port = None
    if not parts.hostname or port is None:
        raise ParameterError(f"--dask {address!r}: expected a scheduler address tcp://HOST:PORT")
    try:
        socket.create_connection((parts.hostname, port), timeout=DASK_CONNECT_TIMEOUT).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ParameterError(f"cannot connect to the Dask scheduler at {address}: {reason}") from None


class _DaskRunner:
    """Submit every point to a Dask distributed scheduler and collect them as they complete."""

    def __init__(self, spec, todo, dask, blas: int | None = None):
        self.spec, self.todo, self.dask, self.blas = spec, list(todo), dask, blas
        self.client: Any = None  # a distributed.Client once started
        self.own_client = False
        self.futures: list = []
        #: the points not computed because the scheduler went away (not model failures: a
        #: resume recomputes them)
        self.lost: list = []

    def start(self) -> None:
        if isinstance(self.dask, str):
            _probe_scheduler(self.dask)
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover
            raise ParameterError("--dask needs the 'distributed' package (pip install 'dask[distributed]')") from None
        if isinstance(self.dask, str):
            try:
                self.client = Client(self.dask, timeout=f"{math.ceil(2 * DASK_CONNECT_TIMEOUT)}s")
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
        import distributed

        index_of = {f.key: idx for f, idx in zip(self.futures, self.todo)}
        pending = list(self.futures)
        cut_off = None  # when the client lost the scheduler (it tries to reconnect meanwhile)
        while pending:
            try:
                done, not_done = distributed.wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except CancelledError:  # (the client gave up on the scheduler and cancelled them)
                self.lost += [index_of[f.key] for f in pending]
                return
            except TimeoutError:
                if getattr(self.client, "status", "running") == "running":
                    cut_off = None
                elif cut_off is None:
                    cut_off = time.monotonic()
                elif time.monotonic() - cut_off > DASK_LOST_AFTER:
                    self.lost += [index_of[f.key] for f in pending]
                    return
                continue
            for fut in done:
                idx = index_of[fut.key]
                try:
                    yield fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                    if self._scheduler_lost(exc):
                        self.lost.append(idx)
                    else:
                        yield _failed(self.spec, idx, f"worker: {_describe_exception(exc)}")
                fut.release()
            pending = list(not_done)

    def _scheduler_lost(self, exc: BaseException) -> bool:
        """Whether a point failed because the connection to the scheduler went (its future
        cancelled, the comm closed), not because of the point itself (KilledWorker, an error)."""
        from distributed.comm import CommClosedError

        if isinstance(exc, (CancelledError, CommClosedError, OSError, TimeoutError)):
            return True
        return getattr(self.client, "status", "running") not in ("running", "newly-created")

    def close(self, interrupted: bool = False) -> None:
        if self.client is not None:
            if self.futures:
                try:
                    self.client.cancel(self.futures)
                except Exception:  # noqa: BLE001, S110 - the client may already be gone
                    pass
            if self.own_client:
                self.client.close()
            self.client = None
