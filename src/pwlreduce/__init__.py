"""pwlreduce: model order reduction of slow–fast continuous piecewise-linear systems."""

from .errors import *  # noqa: F401,F403
from .forcing import Forcing
from .polynomial import EpsPoly
from .system import CPWLSystem, NormalForm

__version__ = "0.1.0"
