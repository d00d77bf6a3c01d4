"""Held-out check of the continuation's closed-form ∂F/∂Ω (jump saltations, keyed and bridged ROMs).

On ``bench/holdout/deadzone_mount.toml`` (a force-driven mount with a bilinear damper and a
two-sided stop: three elements, written for this check and used by no test), for the full model
and its ``auto``, ``min``, ``max`` and ``discontinuous`` ROMs:

- dz(T)/dΩ of one period map from near the periodic orbit at Ω = 0.5, 0.9, 1.3, 2.0, in closed
  form (:func:`pwlreduce.branches._sensitivity.period_map_omega_derivative`) against a 4th-order
  central difference of re-run period maps (h = 1e-4); "FD" where the closed form declines (a
  run that visits a region not in modal form, or a sliding run);
- the continuation FRC over [0.3, 2.5] (grid step 0.05) of the ``auto`` and ``discontinuous``
  ROMs with the closed form and with the forward difference (``omega_family`` disabled): their
  period-map evaluations, the largest difference of their grid solutions and whether their
  special points agree, and the ROM's peak-normalised error in the maximum of x1 against the full
  model's continuation.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/holdout_omega_derivative.py
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from pwlreduce.branches import _continuer, continuation
from pwlreduce.branches._sensitivity import omega_family, period_map_omega_derivative
from pwlreduce.frc import parse_grid
from pwlreduce.models.catalog import load
from pwlreduce.periodic import PeriodMap, shoot
from pwlreduce.reduction import build_model

SYSTEM = Path(__file__).resolve().parent / "holdout" / "deadzone_mount.toml"
OMEGAS = (0.5, 0.9, 1.3, 2.0)


def _central(model, z, omega: float, h: float = 1e-4) -> np.ndarray:
    def end(w):
        return PeriodMap(model.runtime(w)).run(z, 1).z_end

    return (8 * (end(omega + h) - end(omega - h)) - (end(omega + 2 * h) - end(omega - 2 * h))) / (12 * h)


def main() -> None:
    warnings.simplefilter("ignore")
    system = load(system_file=str(SYSTEM), symbolic=False).system
    worst = 0.0
    for variant in ("full", "auto", "min", "max", "discontinuous"):
        model = build_model(system, variant)
        derivs = omega_family(model)
        cells = []
        for om in OMEGAS:
            z = shoot(model, om).z0 + 0.01
            rt = model.runtime(om)
            run = PeriodMap(rt).run(z, 1).run
            got = derivs(om) if derivs is not None and hasattr(run, "raw_events") else None
            w = None if got is None else period_map_omega_derivative(rt, run, got)
            if w is None:
                cells.append("FD")
                continue
            fd = _central(model, z, om)
            err = float(np.max(np.abs(w - fd)) / np.max(np.abs(fd)))
            worst = max(worst, err)
            cells.append(f"{err:.1e}")
        print(f"{variant:<14} dz(T)/dΩ closed form vs central differences at Ω = {OMEGAS}: {', '.join(cells)}")
    print(f"largest relative difference {worst:.1e}")
    span, grid = (0.3, 2.5), parse_grid("0.3:2.5:0.05")
    full = continuation(build_model(system, "full"), span, grid=grid, progress=False)
    rows_full = full.rows(branch=0, on_grid=True)
    x1_full = np.asarray(full.maxima)[rows_full, list(full.output_names).index("x1")]
    for variant in ("auto", "discontinuous"):
        closed = continuation(build_model(system, variant), span, grid=grid, progress=False)
        keep = _continuer.omega_family
        _continuer.omega_family = lambda model: None
        try:
            fd = continuation(build_model(system, variant), span, grid=grid, progress=False)
        finally:
            _continuer.omega_family = keep
        a, b = closed.rows(branch=0, on_grid=True), fd.rows(branch=0, on_grid=True)
        za, zb = np.asarray(closed.z0)[a], np.asarray(fd.z0)[b]
        same = [p.kind for p in closed.special_points] == [p.kind for p in fd.special_points]
        x1 = np.asarray(closed.maxima)[a, list(closed.output_names).index("x1")]
        print(
            f"{variant:<14} continuation: evaluations {closed.attrs['n_flows']} (forward difference: "
            f"{fd.attrs['n_flows']}); grid solutions differ by {np.max(np.abs(za - zb)) / np.abs(zb).max():.1e} "
            f"(relative); special points the same: {same}; max |x1_max ROM − full| / max x1_max full = "
            f"{np.max(np.abs(x1 - x1_full)) / np.max(np.abs(x1_full)):.3g}"
        )


if __name__ == "__main__":
    main()
