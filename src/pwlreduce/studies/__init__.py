"""Parameter studies (see :mod:`pwlreduce.studies.spec`)."""

from .spec import *  # noqa: F401,F403
from .spec import __all__  # noqa: F401
