"""Whether two versions give the same sweeps and continuations (for changes meant to be faster only).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/sweeps_identical.py dump OUT.pkl
    .venv/bin/python bench/sweeps_identical.py compare BEFORE.pkl AFTER.pkl

``dump`` writes, for the reduced models whose per-frequency set-up and region preparation the
engine special-cases (the keyed ``auto`` ROMs of the paper's models, the bump-stop quarter car,
the clearance and the half car, whose regions are built on first entry; the tabled ``min`` ROMs;
the held-out systems of ``bench/holdout/`` with regions that have no eigenbasis: deadzone_mount,
payload_car; sensor_car and stiff_damp; the full car's ``auto``), the maxima, minima, end states
and detected periods of a sweep up and a sweep down (60 + 4 periods; 30 + 3 on the held-out
systems and the full car, on coarser grids), and for the paper's models and two held-out systems
the continuation's frequencies, extrema and Floquet multipliers.  Run it with PYTHONPATH at each
version's src.  ``compare`` (that of ``bench/sensitivity_identical.py``) prints the largest
relative difference of all the numbers (0 for bit-identical results) and fails on a different key.
"""

from __future__ import annotations

import pickle
import warnings

import numpy as np
from _systems import system
from sensitivity_identical import cli

#: (system for bench/_systems.py, variant, grid, periods, continuation range or None)
CASES = (
    ("bilinear-stiffness", "auto", "0.4:2.6:0.05", 60, (0.5, 2.0)),
    ("bilinear-damping", "auto", "0.4:2.6:0.05", 60, (0.5, 2.0)),
    ("bilinear-stiffness", "min", "0.4:2.6:0.05", 60, (0.5, 2.0)),
    ("quarter_car_bump", "auto", "0.3:2.0:0.05", 60, None),
    ("clearance", "auto", "0.3:3.0:0.05", 60, None),
    ("half-car", "auto", "0.3:2.5:0.05", 60, None),
    ("half-car", "min", "0.3:2.5:0.05", 60, None),
    ("deadzone_mount", "auto", "0.3:2.5:0.1", 30, (0.6, 1.6)),
    ("payload_car", "auto", "0.3:2.5:0.1", 30, (0.6, 1.6)),
    ("sensor_car", "auto", "0.3:2.5:0.1", 30, None),
    ("stiff_damp", "auto", "0.3:2.5:0.1", 30, None),
    ("full-car", "auto", "0.5:1.5:0.25", 30, None),
)


def _cplx(a) -> np.ndarray:
    """A complex array as its real and imaginary parts (compare reads real arrays)."""
    a = np.asarray(a)
    return np.stack([a.real, a.imag])


def dump(path: str) -> None:
    from pwlreduce.branches import continuation
    from pwlreduce.frc import SweepOptions, parse_grid, sweep
    from pwlreduce.reduction import build_model

    warnings.simplefilter("ignore")
    out: dict = {}
    for name, variant, grid, periods, span in CASES:
        model = build_model(system(name), variant)
        for direction in ("up", "down"):
            opts = SweepOptions(periods=periods, record=max(1, periods // 20), direction=direction)
            r = sweep(model, parse_grid(grid), opts, progress=False)
            out[(name, variant, direction)] = {
                "maxima": np.asarray(r.maxima),
                "minima": np.asarray(r.minima),
                "z_end": np.asarray(r.z_end),
                "period": np.asarray(r.period, dtype=float),
            }
        if span is not None:
            c = continuation(model, span, progress=False)
            out[(name, variant, "continuation")] = {
                "omega": np.asarray(c.omega),
                "maxima": np.asarray(c.maxima),
                "multipliers": _cplx(c.multipliers),
            }
    with open(path, "wb") as fh:
        pickle.dump(out, fh)
    print(f"{len(out)} entries")


if __name__ == "__main__":
    cli(dump, __doc__)
