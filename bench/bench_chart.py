"""Cost of a stability chart, and the ROMs' charts against the full model's (issue 24).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_chart.py [--rounds R] [--no-eps] [--no-switch]

1. Timing: the period-doubling curve of the paper's bilinear-stiffness oscillator through
   Ω = 2.1255, continued in k⁻ over 1.5 … 3 (both ways from 2) with the step fixed at
   ds = ds_max = 0.0075 in the (Ω, k⁻) plane (about 200 points), in-process
   (:func:`pwlreduce.charts.chart`, full model, default tolerances).  The best of R rounds after
   one untimed warm-up; printed: points, time, time per point, period-map runs (``n_flows``).
2. ``--no-eps`` skips this: the ROMs' curves (auto, min) against the full model's at
   ε = 0.02, 0.01, 0.005 over k⁻ = 1.6 … 2.6: the largest |Ω_ROM − Ω_full| at k⁻ = 1.6, 2, 2.6
   (points of both curves at the same k⁻), its ratio to ε, and the observed order in ε.
3. ``--no-switch`` skips this: the cost of switching at a codim-2 point — the lower fold of the
   bump-stop quarter car's resonance (``quarter_car_bump.toml``, k_b = 40) continued in
   k_b = 38 … 46 (ds_max = 0.5) with and without ``switch=True`` (the damper's grazing curve
   started at the grazing–fold point, k_b ≈ 43.048, and continued both ways); best of R rounds.

Writes nothing; the numbers in docs/charts.md and bench/results/chart.md are this script's output.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np

from pwlreduce.charts import ChartOptions, chart

MODEL, POINT, PARAM = "bilinear-stiffness", ("pd", 2.1255), "k_minus"


def timing(rounds: int) -> None:
    opt = ChartOptions(ds=0.0075, ds_max=0.0075)

    def run():
        return chart(MODEL, POINT, PARAM, (1.5, 3.0), variant="full", options=opt)

    c = run()  # warm-up
    best = math.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        c = run()
        best = min(best, time.perf_counter() - t0)
    ends = ", ".join(f"{sp.kind} at {PARAM} = {sp.value:g}" for sp in c.special_points)
    print(f"chart timing: {MODEL} pd curve in {PARAM} = 1.5 … 3, full model, ds = ds_max = 0.0075")
    print(f"  points: {len(c)}  ({ends})")
    print(f"  time: {best:.3f} s (best of {rounds}), {1e3 * best / len(c):.2f} ms per point")
    print(f"  period-map runs: {c.attrs['n_flows']} ({c.attrs['n_flows'] / len(c):.1f} per point)")


def rom_distance() -> None:
    opt = ChartOptions(ds=0.05, ds_max=0.1)
    span = (1.6, 2.6)
    print(f"ROM charts against the full model's: max |Ω_ROM − Ω_full| at {PARAM} = 1.6, 2, 2.6")
    print(f"  {'variant':<8} {'eps':>7} {'max dΩ':>11} {'dΩ/eps':>9} {'order':>6}")
    for variant in ("auto", "min"):
        prev = None
        for eps in (0.02, 0.01, 0.005):
            f = chart(MODEL, POINT, PARAM, span, variant="full", eps=eps, options=opt)
            r = chart(MODEL, POINT, PARAM, span, variant=variant, eps=eps, options=opt)
            err = 0.0
            for p in (span[0], 2.0, span[1]):
                i, j = np.flatnonzero(f.value == p), np.flatnonzero(r.value == p)
                err = max(err, abs(float(f.omega[i[0]] - r.omega[j[0]])))
            order = "" if prev is None else f"{math.log2(prev / err):.2f}"
            print(f"  {variant:<8} {eps:>7g} {err:>11.3e} {err / eps:>9.4f} {order:>6}")
            prev = err


def switching(rounds: int) -> None:
    from importlib.resources import files

    path = files("pwlreduce.examples") / "quarter_car_bump.toml"
    opt = ChartOptions(ds_max=0.5, omega_window=2e-3)

    def run(switch):
        return chart(None, ("fold", 0.55662), "k_b", (38.0, 46.0), system_file=path, values={"k_b": 40.0},
                     options=opt, switch=switch)  # fmt: skip

    print("switching: bump-stop quarter car, lower fold in k_b = 38 … 46 from k_b = 40")
    for switch in (False, True):
        c = run(switch)  # warm-up
        best = math.inf
        for _ in range(rounds):
            t0 = time.perf_counter()
            c = run(switch)
            best = min(best, time.perf_counter() - t0)
        curves = ", ".join(f"{x.curve_id} {x.kind} {len(x)} points" for x in c.curves())
        print(
            f"  switch={switch!s:<5}: {best:.3f} s (best of {rounds}); {curves}; period-map runs {c.attrs['n_flows']}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-eps", action="store_true", help="skip the ROMs' distance")
    ap.add_argument("--no-switch", action="store_true", help="skip the cost of switching")
    args = ap.parse_args()
    warnings.simplefilter("ignore", UserWarning)
    timing(args.rounds)
    if not args.no_eps:
        rom_distance()
    if not args.no_switch:
        switching(args.rounds)


if __name__ == "__main__":
    main()
