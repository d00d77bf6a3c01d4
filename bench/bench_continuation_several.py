"""Continuation FRCs of the several-element models: full model against its ROMs (issues 21 and 26).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_continuation_several.py
        [--rounds 5] [--variants full auto discontinuous] [--models half-car ...] [--json PATH]

For the half car, the clearance, the two-element chain, the quarter car with a bump stop (issue
21's file, ``examples/quarter_car_bump.toml``) and the full car at ε = 0.01, and each variant:
``branches.continuation`` over the model's range (the ranges of ``bench_compositions.py``) with
the exact solves at its grid, of a new model object per call (built inside the timed call, as a
user's script does), in alternated rounds (forward, then backward); per model the median seconds,
the ratio to the full model's median and the period-map evaluations (the continuation's
``n_flows``: its corrector and tangent runs, and the forward differences of ∂F/∂Ω where there is
no closed form).  The machine is shared: the ratios of one run are the figures to read; for a
before/after comparison run this script against each version's ``src`` (PYTHONPATH), alternated.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import time
import warnings

import numpy as np

from pwlreduce import models
from pwlreduce.branches import continuation
from pwlreduce.frc import parse_grid
from pwlreduce.models.chain import chain
from pwlreduce.reduction import build_model

EPS = 0.01


def _bump(eps: float):
    from pwlreduce.examples import example_path
    from pwlreduce.models.catalog import load

    return load(system_file=str(example_path("quarter_car_bump.toml")), eps=eps, symbolic=False).system


#: model: (system at ε, grid "lo:hi:step")
CASES = {
    "half-car": (lambda eps: models.half_car(eps=eps), "0.3:2.5:0.025"),
    "clearance": (lambda eps: models.clearance(eps=eps), "0.3:3.0:0.025"),
    "chain-2": (lambda eps: chain(eps, n_elements=2), "0.3:2.5:0.025"),
    "bump-stop": (_bump, "0.3:2.0:0.02"),
    "full-car": (lambda eps: models.full_car(eps=eps), "0.3:3.0:0.05"),
}


def _run(factory, variant: str, grid: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = build_model(factory(EPS), variant)
        om = parse_grid(grid)
        return continuation(model, (float(om[0]), float(om[-1])), grid=om, progress=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--variants", nargs="*", default=["full", "auto", "discontinuous"])
    ap.add_argument("--models", nargs="*", default=list(CASES))
    ap.add_argument("--json", default=None, help="write the timings here")
    args = ap.parse_args()
    jobs = [(m, v) for m in args.models for v in args.variants]
    out: dict = {}
    for m, v in jobs:  # warm-up (untimed): the kernel loaded, each model's first build
        try:
            res = _run(CASES[m][0], v, CASES[m][1])
            out[m, v] = {"seconds": [], "n_flows": int(res.attrs.get("n_flows", 0)), "points": len(res)}
        except Exception as exc:  # (a variant a model does not have: its reason)
            out[m, v] = {"error": f"{type(exc).__name__}: {str(exc)[:100]}"}
    ok = [j for j in jobs if "error" not in out[j]]
    for r in range(args.rounds):
        for m, v in ok if r % 2 == 0 else ok[::-1]:
            gc.collect()
            t0 = time.perf_counter()
            _run(CASES[m][0], v, CASES[m][1])
            out[m, v]["seconds"].append(time.perf_counter() - t0)
    print(f"continuation FRCs at ε = {EPS:g}, median of {args.rounds} alternated rounds ({platform.machine()})")
    print(f"{'model':<10} {'variant':<14} {'median [s]':>10} {'/ full':>7} {'evaluations':>12} {'points':>7}")
    for m in args.models:
        full = out.get((m, "full"), {})
        t_full = float(np.median(full["seconds"])) if full.get("seconds") else None
        for v in args.variants:
            d = out[m, v]
            if "error" in d:
                print(f"{m:<10} {v:<14} {d['error']}")
                continue
            t = d["median"] = float(np.median(d["seconds"]))
            ratio = f"{t / t_full:7.2f}" if t_full else f"{'—':>7}"
            print(f"{m:<10} {v:<14} {t:10.3f} {ratio} {d['n_flows']:12d} {d['points']:7d}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({f"{m}/{v}": d for (m, v), d in out.items()}, fh, indent=1)


if __name__ == "__main__":
    main()
