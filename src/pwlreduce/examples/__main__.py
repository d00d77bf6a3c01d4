"""``python -m pwlreduce.examples``: the command is :func:`pwlreduce.cli.examples.main`."""

import sys

from ..cli.examples import main

sys.exit(main())
