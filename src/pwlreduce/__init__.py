"""pwlreduce: model order reduction of slow–fast continuous piecewise-linear systems.

The package imports only its exception classes eagerly; ``Forcing``, ``EpsPoly``, ``CPWLSystem``
and ``NormalForm`` are loaded on first access (so ``pwlreduce --help`` starts fast).
"""

from .errors import *  # noqa: F401,F403

__version__ = "0.1.0"

#: lazily loaded attributes: name → module
_LAZY = {"Forcing": "forcing", "EpsPoly": "polynomial", "CPWLSystem": "system", "NormalForm": "system"}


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
