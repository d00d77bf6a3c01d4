"""Interim: the module moved to numeric.py (split follows)."""

from .numeric import *  # noqa: F401,F403
from .numeric import CHAIN_EPS, __all__  # noqa: F401
