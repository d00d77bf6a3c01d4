"""Interim: the module moved to lmi.py (split follows)."""

from .lmi import *  # noqa: F401,F403
from .lmi import DISTINCT_RTOL, __all__  # noqa: F401
