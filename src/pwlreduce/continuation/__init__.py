"""Continuation of periodic orbits in the forcing frequency Ω (being split into modules)."""

from ._continuer import *  # noqa: F401,F403
from ._continuer import __all__  # noqa: F401
from ._continuer import _Continuer, _Point, _Problem  # noqa: F401
