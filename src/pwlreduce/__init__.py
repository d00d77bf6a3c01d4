"""pwlreduce: model order reduction of slow–fast continuous piecewise-linear systems.

The package imports only its exception classes eagerly; ``Forcing``, ``EpsPoly``, ``CPWLSystem``
and ``NormalForm`` are loaded on first access (so ``pwlreduce --help`` starts fast), and so is
``__version__`` (the installed distribution's version, read by :mod:`importlib.metadata`).
"""

from .errors import *  # noqa: F401,F403

#: lazily loaded attributes: name → module
_LAZY = {"Forcing": "forcing", "EpsPoly": "polynomial", "CPWLSystem": "system", "NormalForm": "system"}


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
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pwlreduce' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | {"__version__"})
