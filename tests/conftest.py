"""Shared pytest configuration for the pwlreduce test suite."""

import os

# Headless plotting: must be set before matplotlib.pyplot is imported anywhere.
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings

settings.register_profile("ci", deadline=None, max_examples=30)
settings.load_profile("ci")
