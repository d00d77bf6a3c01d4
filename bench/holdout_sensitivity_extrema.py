"""Held-out check of the sensitivities' engine-located extrema and modal exponentials.

On ``bench/holdout/payload_car.toml`` (a quarter car carrying a payload on a soft mount with a
stop: four slow and two fast states, two elements; written for this check and used by no test),
for the full model and the ``auto`` and ``min`` ROMs at Ω = 0.6, 1.0, 1.5, 2.2:

- the extrema from the engine's places (``_orbit.orbit_extrema``) against the 400-point grid's
  (``_orbit._extrema_values``): the values (the engine's, both) and the largest difference of
  their times, and the outputs the engine leaves to the grid (ties, kinks, jumps);
- every derivative of :func:`pwlreduce.sensitivity.orbit_sensitivity` in ``k_b``, ``c_plus``,
  ``gap`` and ε against Richardson-extrapolated central differences of re-shot orbits (steps h,
  h/2, h/4, h = 1e-3 |p|): the largest difference relative to the largest derivative of that
  parameter, for the extrema's values and the Floquet multiplier, and for the extrema's times;
- the same derivatives with the regions' modal exponentials and with scipy's exponential of the
  block matrices (``_modal.COND_MAX = 0``): their largest relative difference;
- the cost: ``orbit_sensitivity`` (one parameter: the second of ``--params``, the damper's) / the orbit solve (build from the file's builder +
  shoot): the best of 15 alternated calls of each, and the median over the 15 pairs of their
  ratio (which the machine's drift between pairs does not move), each call after an untimed ``gc.collect()`` (as in
  bench_sensitivity.py: else the cyclic collector's passes, over the objects the accuracy checks
  left, land on whichever call crosses its thresholds).

It also found that ``modal_prepare`` raised numpy's ``LinAlgError`` on the ``auto`` ROM's regions
whose M is singular with a constant term in the forcing (a traceback from ``shoot``): such a
region now has no modal form and runs on the engine's ladder.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/holdout_sensitivity_extrema.py
        [--system FILE --params P …]

(the other held-out files, written for earlier checks and in no test: ``--system
bench/holdout/stiff_damp.toml --params k_minus c_plus delta eps``, ``--system
bench/holdout/deadzone_mount.toml --params k_b c_plus delta eps`` and, written for the cost check of
the batched and shared complex-step rebuilds, ``--system bench/holdout/absorber_stop.toml --params
k_b c_a_plus gap eps``).
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from systems import richardson_reference  # noqa: E402  (the sensitivity tests' reference)

from pwlreduce.models.catalog import load  # noqa: E402
from pwlreduce.periodic import ShootingOptions, shoot  # noqa: E402
from pwlreduce.reduction import build_model  # noqa: E402
from pwlreduce.sensitivity import _modal, orbit_sensitivity  # noqa: E402
from pwlreduce.sensitivity import _orbit as O  # noqa: E402

SYSTEM = Path(__file__).resolve().parent / "holdout" / "payload_car.toml"
OMEGAS = (0.6, 1.0, 1.5, 2.2)
VARIANTS = ("full", "auto", "min")
PARAMS = ("k_b", "c_plus", "gap", "eps")
OPTS = ShootingOptions(tol=1e-12)


def _system():
    """The held-out system, read from its file (what the orbit solve of the cost includes too)."""
    return load(system_file=str(SYSTEM), symbolic=False).system


def _places(omega, variant):
    model = build_model(_system(), variant, 1)
    rt = model.runtime(omega)
    orbit = shoot(model, omega, None, options=OPTS)
    T = rt.period
    run = O.base_run(rt, T, orbit.z0, OPTS, 1, "holdout")
    eng_v, _ = O.orbit_extrema(rt, run, T, 1, orbit.z0, OPTS.method, 1000, "holdout")
    grid_v, _ = O._extrema_values(rt, O._Orbit(rt, run, T, 1), run)
    _, _, left = O._engine_extrema(rt, run, T, orbit.z0, OPTS.method, 1000, "holdout", range(len(rt.output_names)))
    same = all(eng_v[k] == grid_v[k] for k in grid_v if "_t_" not in k)
    dt = max(abs(eng_v[k] - grid_v[k]) for k in grid_v if "_t_" in k) / T
    return same, dt, [rt.output_names[i] for i in left]


def _cost(omega, variant) -> tuple[float, float]:
    """(best forward / best orbit, the median over the 15 pairs of forward / orbit)."""
    eps, build = O._builder(None, SYSTEM)  # (the sensitivities' builder: the file read once)
    times: dict[str, list[float]] = {"orbit": [], "forward": []}
    for _ in range(15):
        O._BUILT.clear()
        gc.collect()  # (untimed, as in bench_sensitivity.py: the collector's passes not on one case)
        t0 = time.perf_counter()
        shoot(build_model(build(eps, {}), variant, 1), omega, None, options=OPTS)
        times["orbit"].append(time.perf_counter() - t0)
        O._BUILT.clear()
        gc.collect()
        t0 = time.perf_counter()
        orbit_sensitivity(None, omega, [PARAMS[1]], variant, system_file=SYSTEM)
        times["forward"].append(time.perf_counter() - t0)
    paired = float(np.median(np.array(times["forward"]) / np.array(times["orbit"])))
    return min(times["forward"]) / min(times["orbit"]), paired


def main() -> None:
    global SYSTEM, PARAMS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--system", default=str(SYSTEM))
    ap.add_argument("--params", nargs="+", default=list(PARAMS))
    args = ap.parse_args()
    SYSTEM, PARAMS = Path(args.system), tuple(args.params)
    warnings.simplefilter("ignore")
    print(f"held out: {SYSTEM.name}\n")
    print(
        "| Ω | variant | extrema: values equal, max |Δt|/T, left to the grid | max rel. error: values, Floquet | times | modal vs expm | forward / orbit: best; paired |"
    )
    print("|---|---|---|---|---|---|---|")
    for omega in OMEGAS:
        for variant in VARIANTS:
            same, dt, left = _places(omega, variant)
            O._BUILT.clear()
            s = orbit_sensitivity(None, omega, list(PARAMS), variant, system_file=SYSTEM)
            keep = _modal.COND_MAX
            _modal.COND_MAX = 0.0
            O._BUILT.clear()
            s_expm = orbit_sensitivity(None, omega, list(PARAMS), variant, system_file=SYSTEM)
            _modal.COND_MAX = keep
            err_v = err_t = err_m = 0.0
            eps = s.parameter_values["eps"]
            for p in PARAMS:
                ref = richardson_reference(
                    None, omega, p, variant, s.parameter_values[p], eps, s.orbit.z0, 1e-3, system_file=SYSTEM
                )
                got = s.derivatives[p]
                scale = max(abs(ref[k]) for k in got if "_t_" not in k and k != "period")
                tscale = max([abs(ref[k]) for k in got if "_t_" in k] + [1e-300])
                for k, v in got.items():
                    if k == "period":
                        continue
                    if "_t_" in k:
                        err_t = max(err_t, abs(v - ref[k]) / tscale)
                    else:
                        err_v = max(err_v, abs(v - ref[k]) / scale)
                    err_m = max(err_m, abs(v - s_expm.derivatives[p][k]) / (tscale if "_t_" in k else scale))
            ratio, paired = _cost(omega, variant)
            print(
                f"| {omega:g} | {variant} | {same}, {dt:.1e}, {', '.join(left) or '—'} | {err_v:.1e} | {err_t:.1e} "
                f"| {err_m:.1e} | {ratio:.2f}; {paired:.2f} |"
            )


if __name__ == "__main__":
    main()
