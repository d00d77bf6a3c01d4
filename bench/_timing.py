"""Timing helper shared by the benchmarks."""

from __future__ import annotations

import time

import numpy as np


def best_of(fn, repeat: int, warmup: bool = True) -> float:
    """The shortest wall time of ``repeat`` calls of ``fn`` (after one untimed call if ``warmup``)."""
    if warmup:
        fn()  # numba cache, per-model set-up
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best
