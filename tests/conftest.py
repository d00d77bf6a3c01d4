"""Shared pytest configuration for the pwlreduce test suite."""

import os

# Headless plotting: must be set before matplotlib.pyplot is imported anywhere.
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings

settings.register_profile("ci", deadline=None, max_examples=30)
settings.load_profile("ci")


# The models' matrices are tiny: OpenBLAS's thread pool only costs (a 2×2 LU solve took ~8 ms with
# 2 threads on a loaded 2-core machine against ~20 µs with 1), so the tests run single-threaded BLAS.
from threadpoolctl import threadpool_limits  # noqa: E402

_BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")
