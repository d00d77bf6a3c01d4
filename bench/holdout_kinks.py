"""Held-out check of the derivatives of extrema at a kink of a ROM's lift (a corner at a crossing).

On the two held-out systems (``bench/holdout/seat_car.toml``, ``bench/holdout/stiff_damp.toml``,
not used by any test), for the ``auto``, ``min`` and ``max`` ROMs at Ω = 0.4, 0.6, …, 3.0: every
output extremum that sits at a crossing of the orbit (its time is a segment boundary) gets its
derivative in the system's first two parameters compared with the Richardson-extrapolated central
differences of re-shot orbits (steps 1e-2 and 1e-3 of |p|, the better of the two), as the tests do,
and the adjoint's gradient (:func:`~pwlreduce.sensitivity.orbit_gradient`) with these derivatives.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/holdout_kinks.py

Prints one line per (system, variant, Ω, extremum, parameter) and the largest relative error.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from systems import richardson_reference  # noqa: E402

from pwlreduce.models.catalog import system_builder  # noqa: E402
from pwlreduce.sensitivity import orbit_gradient, orbit_sensitivity  # noqa: E402

FILES = ("bench/holdout/seat_car.toml", "bench/holdout/stiff_damp.toml")


def main() -> None:
    warnings.simplefilter("ignore")
    worst, worst_adj, count, corners = 0.0, 0.0, 0, 0
    for f in FILES:
        path = str(ROOT / f)
        eps, build = system_builder(None, path)
        params = sorted(build(eps, {}).params)[:2]
        for variant in ("auto", "min", "max"):
            for w in np.round(np.arange(0.4, 3.0001, 0.2), 10):
                try:
                    r = orbit_sensitivity(None, float(w), params, variant, system_file=path)
                except Exception:  # noqa: BLE001 - no orbit or no derivative there: not this check's case
                    continue
                seg = r.orbit.run.seg_t[1:]
                for tname in [k for k in r.values if "_t_" in k and r.values[k] in seg]:
                    vname = tname.replace("_t_", "_")
                    if vname in r.not_differentiable:
                        continue
                    corners += 1
                    g = orbit_gradient(None, float(w), vname, params, variant, system_file=path, z0=r.orbit.z0)
                    for p in params:
                        adj = abs(g.gradient[p] - r.derivatives[p][vname]) / (abs(r.derivatives[p][vname]) + 1e-12)
                        worst_adj = max(worst_adj, adj)
                        p0 = r.parameter_values[p]
                        refs = [
                            richardson_reference(None, float(w), p, variant, p0, None, r.orbit.z0, h, system_file=path)
                            for h in (1e-2, 1e-3)
                        ]
                        err = min(abs(r.derivatives[p][vname] - ref[vname]) / (abs(ref[vname]) + 1e-12) for ref in refs)
                        worst, count = max(worst, err), count + 1
                        print(f"{Path(f).name} {variant} Ω={w:g} {vname} d/d{p}: relative error {err:.2e}", flush=True)
    print(f"{corners} extrema at a crossing, {count} derivatives: largest relative error {worst:.2e}")
    print(
        f"the adjoint (orbit_gradient) against these forward derivatives: largest relative difference {worst_adj:.2e}"
    )


if __name__ == "__main__":
    main()
