"""Held-out check of stop 39's keyed set-up changes on a system written for it after the code.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/holdout_setup.py dump OUT.pkl
    .venv/bin/python bench/holdout_setup.py compare BEFORE.pkl AFTER.pkl

``bench/holdout/double_stop_car.toml`` (issue 21's quarter car with a bilinear damper, a bump stop
and a rebound stop; its ``auto`` ROM has a region without an eigenbasis) was in no test or benchmark.
``dump`` sweeps its full, ``auto`` and discontinuous models (Ω = 0.3:2.5:0.02, 60 + 4 periods) and
continues the ``auto`` ROM over [0.5, 2.0], writes every number, and prints each ROM's error E
against the full model (issue 21's measure: the largest |A_rom − A_full| over the full model's
period-1 frequencies over the largest A_full, A half the peak-to-peak of x1).  Run it at two
versions' ``src`` and ``compare`` the dumps (``bench/sensitivity_identical.py``'s compare).
"""

from __future__ import annotations

import pickle
import warnings

import numpy as np
from _systems import system
from sensitivity_identical import cli


def dump(path: str) -> None:
    from pwlreduce.branches import continuation
    from pwlreduce.frc import SweepOptions, parse_grid, sweep
    from pwlreduce.reduction import build_model

    warnings.simplefilter("ignore")
    sysm, out = system("double_stop_car"), {}
    for variant in ("full", "auto", "discontinuous"):
        r = sweep(
            build_model(sysm, variant), parse_grid("0.3:2.5:0.02"), SweepOptions(periods=60, record=4), progress=False
        )
        out[variant] = {k: np.asarray(getattr(r, k), dtype=float) for k in ("maxima", "minima", "period", "z_end")}
    c = continuation(build_model(sysm, "auto"), (0.5, 2.0), progress=False)
    mult = np.asarray(c.multipliers)
    out["auto-continuation"] = {
        "omega": np.asarray(c.omega),
        "maxima": np.asarray(c.maxima),
        "multipliers": np.stack([mult.real, mult.imag]),
    }
    with open(path, "wb") as fh:
        pickle.dump(out, fh)
    full = out["full"]
    p1 = full["period"] == 1
    amp = lambda o: 0.5 * (o["maxima"][:, 0] - o["minima"][:, 0])  # noqa: E731
    for variant in ("auto", "discontinuous"):
        err = np.max(np.abs(amp(out[variant])[p1] - amp(full)[p1])) / np.max(amp(full)[p1])
        print(f"{variant}: E = {err:.4f} = {err / sysm.eps:.2f} ε over {int(p1.sum())} period-1 frequencies")


if __name__ == "__main__":
    cli(dump, __doc__)
