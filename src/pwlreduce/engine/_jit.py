"""The decorator of the compiled kernel: numba's ``njit``, or the ahead-of-time compiled kernel.

``pwlreduce warmup`` compiles the kernel's entry points (``propagate``, ``dense_modal``,
``modal_prepare``, ``omega_sensitivity``) ahead of
time (:mod:`._aot`, numba.pycc) into an extension module next to ``_kernels.py`` whose name holds
a hash of the kernel's source, of its callers ``exact.py``, ``_regions.py`` and ``_grow.py`` (the argument types) and of numpy's
version.  When that module is there, :func:`njit` returns its function for an entry point and
the plain Python function for every helper (called only inside the compiled code), and numba is
never imported: that saves its import and the set-up of its compiler (about 0.4 s of every
command that runs the kernel).  Otherwise (no module, a stale hash, ``PWLREDUCE_NO_AOT=1``)
:func:`njit` is ``numba.njit`` and numba's on-disk cache serves as before.
"""

from __future__ import annotations

import hashlib
import importlib
import os
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent
#: the files whose content the compiled module depends on
_SOURCES = ("_kernels.py", "exact.py", "_regions.py", "_grow.py")
#: the prefix of the ahead-of-time module's name
PREFIX = "_kernels_aot_"


def aot_module_name() -> str:
    """The name of the ahead-of-time module matching the current sources (``_kernels_aot_<hash>``)."""
    h = hashlib.sha256()
    for name in _SOURCES:
        h.update((_HERE / name).read_bytes())
    h.update(np.__version__.encode())
    return PREFIX + h.hexdigest()[:16]


def _load():
    if os.environ.get("PWLREDUCE_NO_AOT"):
        return None
    try:
        return importlib.import_module(f"{__package__}.{aot_module_name()}")
    except (ImportError, OSError):
        return None


#: the ahead-of-time compiled kernel, or None (numba's JIT)
AOT = _load()


def njit(**options):
    """``numba.njit(**options)``, or, with the ahead-of-time module loaded, its compiled function
    for an entry point and the undecorated function for a helper."""
    if AOT is None:
        from numba import njit as _njit

        return _njit(**options)

    def use_aot(fn):
        return getattr(AOT, fn.__name__, fn)

    return use_aot
