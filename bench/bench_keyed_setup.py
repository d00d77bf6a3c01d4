"""What a model costs per frequency before the kernel runs: its runtime form and the engine's data.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_keyed_setup.py [--repeat 7]

For the full models and the ``auto`` ROMs (keyed: regions built on first entry) of the paper's two
models, the half car, the clearance and the bump-stop quarter car (ε = 0.01): a new model object
meets its orbits' regions first (64 periods from rest at Ω = 1, then 20 periods at 23 frequencies
across the grid), then ``model.runtime(Ω)`` is timed at 221 new frequencies of the grid's range,
and ``engine.exact._kernel_data`` (region data and output watches, the sweep's own call) on those
forms.  Each figure is the best over ``--repeat`` new model objects of the mean per frequency:
the machine is shared, and the best of several is what the code costs.  Run it with PYTHONPATH at
another version's src to compare versions (the script needs nothing that version lacks).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from _systems import system

#: (system for bench/_systems.py, frequency range)
SYSTEMS = (
    ("bilinear-stiffness", (0.4, 2.6)),
    ("bilinear-damping", (0.4, 2.6)),
    ("half-car", (0.3, 2.5)),
    ("clearance", (0.3, 3.0)),
    ("quarter_car_bump", (0.3, 2.0)),
)


def setup_costs(name: str, variant: str, span: tuple, repeat: int) -> tuple[float, float]:
    """(runtime form, kernel data) per frequency in seconds, the best over ``repeat`` models."""
    from pwlreduce.engine import exact
    from pwlreduce.periodic import PeriodMap
    from pwlreduce.reduction import build_model

    best_rt = best_kd = np.inf
    sysm = system(name)
    for rep in range(repeat):
        model = build_model(sysm, variant)
        rt = model.runtime(1.0)
        PeriodMap(rt).run(np.zeros(rt.n_states), 64)
        for om in np.linspace(*span, 23):
            PeriodMap(model.runtime(float(om))).run(np.zeros(rt.n_states), 20)
        oms = np.linspace(span[0] + 0.01, span[1] - 0.01, 221) + 1e-4 * rep
        t = time.perf_counter()
        forms = [model.runtime(float(o)) for o in oms]
        t_rt = time.perf_counter() - t
        t = time.perf_counter()
        for form in forms:
            exact._kernel_data(form, exact._DEFAULT, True)
        t_kd = time.perf_counter() - t
        best_rt, best_kd = min(best_rt, t_rt / oms.size), min(best_kd, t_kd / oms.size)
    return float(best_rt), float(best_kd)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print("| model | variant | runtime form / Ω | region + watch data / Ω | together |")
    print("|---|---|---|---|---|")
    for name, span in SYSTEMS:
        for variant in ("full", "auto"):
            t_rt, t_kd = setup_costs(name, variant, span, args.repeat)
            print(f"| {name} | {variant} | {1e6 * t_rt:.0f} µs | {1e6 * t_kd:.0f} µs | {1e6 * (t_rt + t_kd):.0f} µs |")


if __name__ == "__main__":
    main()
