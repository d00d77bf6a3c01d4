"""pwlreduce: model order reduction of slow–fast continuous piecewise-linear systems.

One entry function per job, in the style of ``scipy.integrate.solve_ivp``; options are frozen,
validated objects passed by keyword, and the same keyword means the same thing everywhere
(``method``: the integrator, ``"exact"``/:class:`Exact` or ``"scipy"``/:class:`Scipy`):

============================  ======================================================
job                           entry
============================  ======================================================
define a system               :class:`CPWLSystem`, :func:`bilinear_damping`, :func:`bilinear_stiffness`, :func:`read_system_file`, ``pwlreduce.chain.chain``
manifolds                     :func:`slow_manifold`, :func:`critical_manifold`
reduced models                :func:`build_model` (``"full"``, ``"critical"``, ``"min"``, ``"max"``, ``"discontinuous"``, ``"auto"``), ``pwlreduce.reduce.reduce``
simulate                      ``pwlreduce.simulate.simulate``, :func:`flow`, :func:`filippov_flow`
periodic orbits               :class:`PeriodMap`, :func:`shoot` (:class:`ShootingOptions`)
FRCs                          :func:`sweep` (:class:`SweepOptions`), ``pwlreduce.continuation.continuation`` (:class:`ContinuationOptions`), :func:`compute_frc`, :func:`frc_error`
convergence                   :func:`check_convergence`
parameter studies             :func:`run_study`
the paper                     ``pwlreduce.reproduce.reproduce``
============================  ======================================================

Everything but the exception classes is loaded on first access (so ``import pwlreduce`` and
``pwlreduce --help`` stay fast).  The entry functions named like their module (``simulate``,
``reduce``, ``continuation``, ``chain``, ``reproduce``) are not re-exported here: importing the
module binds its name on the package, so the function could not be reached reliably as
``pwlreduce.simulate``; use ``from pwlreduce.simulate import simulate``.
"""

from .errors import *  # noqa: F401,F403
from .errors import __all__ as _errors_all

__version__ = "0.1.0"

#: lazily loaded attributes: name → module
_LAZY = {
    "Forcing": "forcing",
    "EpsPoly": "polynomial",
    "CPWLSystem": "system",
    "NormalForm": "system",
    "bilinear_damping": "models",
    "bilinear_stiffness": "models",
    "read_system_file": "systemfile",
    "slow_manifold": "manifolds",
    "critical_manifold": "manifolds",
    "build_model": "reduce",
    "full_model": "reduce",
    "flow": "simulate",
    "filippov_flow": "simulate",
    "Exact": "simulate",
    "Scipy": "simulate",
    "Trajectory": "simulate",
    "PWAModel": "runtime",
    "PeriodMap": "periodic",
    "shoot": "periodic",
    "ShootingOptions": "periodic",
    "sweep": "frc",
    "SweepOptions": "frc",
    "compute_frc": "frc",
    "frc_error": "frc",
    "ContinuationOptions": "continuation",
    "check_convergence": "convergence",
    "run_study": "studies",
}

__all__ = ["__version__", *_LAZY, *_errors_all]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pwlreduce' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
