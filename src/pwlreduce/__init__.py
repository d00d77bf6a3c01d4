"""pwlreduce: model order reduction of slow–fast continuous piecewise-linear systems.

One entry function per job, in the style of ``scipy.integrate.solve_ivp``; options are frozen,
validated objects passed by keyword, and the same keyword means the same thing everywhere
(``method``: the integrator, ``"exact"``/:class:`Exact` or ``"scipy"``/:class:`Scipy`):

>>> import pwlreduce as pr
>>> system = pr.bilinear_damping(eps=0.01)                 # the paper's quarter car (Sect. 2)
>>> rom = pr.reduce(system, "auto")                        # a continuous reduced model
>>> traj = pr.simulate(rom, (0.0, 50.0), omega=0.94)       # exact, event-located
>>> res = pr.sweep(rom, [0.8, 0.9, 1.0])                   # steady periodic responses
>>> branch = pr.continuation(pr.full_model(system), (0.5, 1.5))  # a whole FRC, with stability

The package is layered, lowest first (each imports only from the layers below it):

* ``system`` — :class:`HingeSystem` (m piecewise-linear elements, the one internal form),
  :class:`CPWLSystem` (the paper's two regions, converted to it), the forcing; ``files`` —
  system files and FRC files; ``models`` — the shipped systems; ``symbolic`` — the symbolic
  derivation;
* ``runtime`` — :class:`PWAModel`, the one runtime form of every model at one Ω;
* ``reduction`` — slow manifolds, :func:`full_model`, :func:`reduce` (critical, discontinuous,
  min/max/far-field lattices, the bridged ``auto``), the convergence LMI and checks;
* ``engine`` — the exact event-driven simulator and Filippov sliding (:func:`simulate`,
  :func:`flow`); ``periodic`` — period maps and shooting;
* ``branches`` — pseudo-arclength continuation (:func:`continuation`); ``frc`` — sweeps and
  FRCs; ``studies`` — parameter studies on a cluster; ``plot``; ``reproduce`` — every figure of
  the paper; ``cli`` — the command line.

The old module paths of release 0.x (``pwlreduce.simulate``, ``pwlreduce.reduce``,
``pwlreduce.continuation``, ``pwlreduce.hinge_models``, …) still import, with a
DeprecationWarning naming the new one, for one release.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

from .errors import *  # noqa: F401,F403
from .errors import __all__ as _errors_all

#: lazily loaded attributes: name → module
_LAZY = {
    "Forcing": "system.forcing",
    "EpsPoly": "system.polynomial",
    "CPWLSystem": "system.cpwl",
    "NormalForm": "system.cpwl",
    "HingeSystem": "system.hinge",
    "Element": "system.hinge",
    "as_hinge": "system.hinge",
    "clearance_elements": "system.hinge",
    "lattice_choices": "reduction.lattice",
    "bilinear_damping": "models.paper",
    "bilinear_stiffness": "models.paper",
    "half_car": "models.vehicles",
    "full_car": "models.vehicles",
    "clearance": "models.vehicles",
    "read_system_file": "files.system_file",
    "slow_manifold": "reduction.manifolds",
    "critical_manifold": "reduction.manifolds",
    "reduce": "reduction.build",
    "build_model": "reduction.build",
    "full_model": "reduction.build",
    "simulate": "engine",
    "flow": "engine",
    "filippov_flow": "engine",
    "Exact": "engine",
    "Scipy": "engine",
    "Trajectory": "engine",
    "PWAModel": "runtime.form",
    "PeriodMap": "periodic",
    "shoot": "periodic",
    "ShootingOptions": "periodic",
    "sweep": "frc",
    "SweepOptions": "frc",
    "compute_frc": "frc",
    "frc_error": "frc",
    "continuation": "branches",
    "ContinuationOptions": "branches",
    "check_convergence": "reduction.convergence",
    "run_study": "studies",
}

#: the module paths before the layer folders (one release): old → new
_MOVED = {
    "forcing": "system.forcing",
    "polynomial": "system.polynomial",
    "hinge": "system.hinge",
    "systemfile": "files.system_file",
    "systemfile_hinge": "files.element_tables",
    "frc_io": "files.frc_file",
    "hinge_models": "models.vehicles",
    "chain": "models.chain",
    "catalog": "models.catalog",
    "selector": "runtime.selector",
    "manifolds": "reduction.manifolds",
    "reduce": "reduction.build",
    "hinge_reduce": "reduction.rom",
    "hinge_lattice": "reduction.lattice",
    "hinge_bridge": "reduction.bridged",
    "hinge_deep": "reduction.deep",
    "hinge_keyed": "reduction.keyed",
    "hinge_tables": "reduction.tables",
    "convergence": "reduction.convergence",
    "checks": "reduction.checks",
    "simulate": "engine",
    "continuation": "branches",
    "hinge_study": "studies.measures",
    "hinge_nearfield": "studies.nearfield",
    "orders": "studies.orders",
}

#: the layers, reachable as attributes (``pr.models``) without an import of their own
_SUBPACKAGES = frozenset(
    ("system", "files", "models", "runtime", "reduction", "engine", "branches", "studies", "symbolic", "reproduce")
)

__all__ = ["__version__", *_LAZY, *_errors_all]  # noqa: F405  (__version__: served by __getattr__)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(__name__)
    except PackageNotFoundError:  # a source tree on sys.path that was never installed
        return "0+unknown"


def __getattr__(name: str):
    if name == "__version__":
        globals()[name] = value = _version()
        return value
    if name in _SUBPACKAGES:  # ``pr.models.half_car``: the layer imported on first use, as scipy's are
        return importlib.import_module(f".{name}", __name__)
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pwlreduce' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | _SUBPACKAGES | {"__version__"})


class _Package(types.ModuleType):
    """The package's module type: importing an old path (``pwlreduce.simulate``) binds the module
    on the package, as every import does; the functions of the same name (:func:`simulate`,
    :func:`reduce`, :func:`continuation`) keep their place."""

    def __setattr__(self, name, value):
        if isinstance(value, types.ModuleType) and _LAZY.get(name) is not None and name in _MOVED:
            return
        super().__setattr__(name, value)


class _OldPaths(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """``pwlreduce.<old>[.sub]`` → the module at its new path (:data:`_MOVED`), the same module
    object (so classes and caches are shared), with a DeprecationWarning."""

    def find_spec(self, fullname, path, target=None):
        rest = fullname[len(__name__) + 1 :] if fullname.startswith(__name__ + ".") else None
        if rest is None:
            return None
        head, _, tail = rest.partition(".")
        new = _MOVED.get(head)
        if new is None:
            return None
        return importlib.util.spec_from_loader(
            fullname, self, origin=f"{__name__}.{new}" + (f".{tail}" if tail else "")
        )

    def create_module(self, spec):
        warnings.warn(
            f"{spec.name} is now {spec.origin}; the old path goes in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return importlib.import_module(spec.origin)

    def exec_module(self, module):
        pass


sys.modules[__name__].__class__ = _Package
if not any(isinstance(f, _OldPaths) for f in sys.meta_path):
    sys.meta_path.insert(0, _OldPaths())
