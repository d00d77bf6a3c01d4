"""Ahead-of-time compilation of the kernel's entry points (numba.pycc), for ``pwlreduce warmup``.

:func:`build` exports each entry point of :mod:`._kernels` with the one signature numba's JIT
compiled for it (the kernel must have run once in this process) into the extension module
:func:`._jit.aot_module_name` next to ``_kernels.py``, which :mod:`._jit` loads from then on.
It needs a C compiler and numba.pycc; where either is missing it reports why and the JIT stays.
"""

from __future__ import annotations

import os
import shutil
import sysconfig
import tempfile
import warnings
from pathlib import Path

from ._jit import _HERE, PREFIX, aot_module_name

#: the kernel's functions that Python calls
ENTRY_POINTS = ("propagate", "dense_modal", "modal_prepare", "omega_sensitivity")


def module_path() -> Path:
    """Where the ahead-of-time module for the current sources lives."""
    return _HERE / (aot_module_name() + sysconfig.get_config_var("EXT_SUFFIX"))


def build() -> Path:
    """Compile the entry points ahead of time; returns the module's path.

    Raises
    ------
    RuntimeError
        When an entry point has not exactly one compiled signature (run the kernel first), or
        numba.pycc or the C compiler fails (the message says which).
    """
    from . import _kernels as K

    sigs = {}
    for name in ENTRY_POINTS:
        disp = getattr(K, name)
        found = getattr(disp, "nopython_signatures", None)
        if found is None:
            raise RuntimeError(f"{name} is not a numba dispatcher (the ahead-of-time module is already loaded?)")
        if len(found) != 1:
            raise RuntimeError(f"{name} has {len(found)} compiled signatures, expected exactly 1")
        sigs[name] = (disp, found[0])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from numba.pycc import CC
    except ImportError as exc:
        raise RuntimeError(f"numba.pycc is not available ({exc})") from None
    target = module_path()
    with tempfile.TemporaryDirectory(prefix="pwlreduce_aot_") as tmp:
        cc = CC(aot_module_name())
        cc.output_dir = tmp
        cc.verbose = False
        for name, (disp, sig) in sigs.items():
            cc.export(name, sig)(disp.py_func)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cc.compile()
        except Exception as exc:  # the C compiler or the linker (distutils raises its own classes)
            raise RuntimeError(f"numba.pycc failed: {type(exc).__name__}: {exc}") from None
        built = Path(tmp) / target.name
        if not built.exists():
            raise RuntimeError(f"numba.pycc wrote no {target.name}")
        partial = target.with_name(target.name + ".part")
        shutil.copyfile(built, partial)
        os.replace(partial, target)
    return target


def remove_stale() -> list[Path]:
    """Delete ahead-of-time modules of older sources; returns their paths."""
    keep = module_path().name
    gone = []
    for path in _HERE.glob(PREFIX + "*"):
        if path.name != keep:
            path.unlink(missing_ok=True)
            gone.append(path)
    return gone
