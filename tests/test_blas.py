"""pwlreduce._util.single_blas: one BLAS thread inside, the previous limit restored after, and
threadpoolctl's scan of the loaded libraries made once, not at every orbit solve."""

from __future__ import annotations

import threadpoolctl

from pwlreduce._util import single_blas


def _blas_threads() -> set[int]:
    return {d["num_threads"] for d in threadpoolctl.threadpool_info() if d["user_api"] == "blas"}


def test_single_blas_limits_and_restores():
    if not _blas_threads():  # pragma: no cover - no BLAS that threadpoolctl controls
        return
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        assert _blas_threads() == {2}
        with single_blas():
            assert _blas_threads() == {1}
            with single_blas():  # nested: nothing to do
                assert _blas_threads() == {1}
            assert _blas_threads() == {1}
        assert _blas_threads() == {2}


def test_single_blas_scans_the_libraries_once(monkeypatch):
    with single_blas():  # (the controller made, if it was not)
        pass
    made = []
    real = threadpoolctl.ThreadpoolController

    class Counting(real):
        def __init__(self, *args, **kwargs):
            made.append(1)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(threadpoolctl, "ThreadpoolController", Counting)
    for _ in range(5):
        with single_blas():
            pass
    assert made == []
