"""Cost of an FRC peak's and of a special point's sensitivities (issue 23, item 1).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_peak.py [--repeat R]

Times (best of R after one untimed call, :func:`_timing.best_of`; before each timed call the
models that ``orbit_sensitivity`` keeps, ``_orbit._BUILT``, are cleared, untimed, so that every
call builds its models as the first one does):

- ``orbit``: one orbit solve at the peak's frequency (build the model, shoot, tol 1e-12);
- ``peak``: :func:`pwlreduce.sensitivity.frc_peak_sensitivity` over Ω ∈ [0.5, 1.5] (41 grid
  frequencies) of x1's peak with one parameter, and its count of orbit solves and sensitivities;
- ``special``: :func:`pwlreduce.charts.special_point_sensitivity` of the bilinear-stiffness
  oscillator's period doubling at Ω ≈ 2.1255 in k⁻ and of the clearance's grazing of gap+ at
  Ω ≈ 0.707 in the gap (the continuation in Ω that finds the start point included).

Prints a Markdown table; bench/results/peak.md is its output.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _timing import best_of  # noqa: E402

from pwlreduce.charts import ChartOptions, special_point_sensitivity  # noqa: E402
from pwlreduce.models.catalog import system_builder  # noqa: E402
from pwlreduce.periodic import ShootingOptions, shoot  # noqa: E402
from pwlreduce.reduction.build import build_model  # noqa: E402
from pwlreduce.sensitivity import _orbit, frc_peak_sensitivity  # noqa: E402


def _cold() -> None:
    """Forget the models orbit_sensitivity keeps (absent before they were kept)."""
    getattr(_orbit, "_BUILT", {}).clear()


PEAKS = (
    ("bilinear-damping", "full", "c_minus"),
    ("bilinear-damping", "auto", "c_minus"),
    ("bilinear-stiffness", "full", "k_minus"),
    ("clearance", "full", "gap"),
)
SPECIAL = (
    ("bilinear-stiffness", ("pd", 2.1255), "k_minus", 0.1),
    ("clearance", ("grazing", 0.707), "gap", 0.2),
)
BAND = (0.5, 1.5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print("| model | variant | parameter | orbit (ms) | peak (s) | peak / orbit | solves |")
    print("|---|---|---|---|---|---|---|")
    for model, variant, param in PEAKS:
        eps, build = system_builder(model)
        res = frc_peak_sensitivity(model, BAND, [param], "x1", variant)
        w = res.values["x1_peak_omega"]
        opts = ShootingOptions(tol=1e-12)
        t_orb = best_of(lambda: shoot(build_model(build(eps, {}), variant, 1), w, None, options=opts), args.repeat)
        t_pk = best_of(lambda: frc_peak_sensitivity(model, BAND, [param], "x1", variant), args.repeat, setup=_cold)
        print(
            f"| {model} | {variant} | {param} | {1e3 * t_orb:.1f} | {t_pk:.2f} | {t_pk / t_orb:.0f} | "
            f"{res.orbit_solves} |"
        )
    print()
    print("| model | point | parameter | special (s) |")
    print("|---|---|---|---|")
    for model, point, param, window in SPECIAL:
        opt = ChartOptions(omega_window=window)
        t = best_of(
            lambda: special_point_sensitivity(model, point, [param], "full", options=opt), args.repeat, setup=_cold
        )
        print(f"| {model} | {point[0]} at {point[1]:g} | {param} | {t:.2f} |")


if __name__ == "__main__":
    main()
