"""Interim: the module moved to system.py (split follows)."""

from .system import *  # noqa: F401,F403
from .system import __all__  # noqa: F401
