"""Cost of the parameter sensitivities against the orbit solve (issue 23, item 1).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_sensitivity.py [--rounds R] [--variant V]

For the paper's quarter car (bilinear damping, Ω = 0.9), the bilinear-stiffness oscillator
(Ω = 1), the half car (Ω = 8) and the clearance (Ω = 1), full model (or the ROM ``--variant``), in one process and in
alternated rounds (each round times every case once; the best of R rounds is kept, after one
untimed warm-up round), it times:

- ``orbit``: the orbit solve itself — building the model and shooting the periodic orbit
  (:func:`pwlreduce.periodic.shoot`, tol 1e-12), what every derivative needs;
- ``build``: building the model and its runtime form at Ω alone (part of ``orbit``), and
  ``rebuild (cs)``: the runtime arrays' derivative in one parameter (the ``forward`` case's) as
  :func:`~pwlreduce.sensitivity._orbit.array_derivative` takes it, one complex-step rebuild where
  it applies (what each parameter of a gradient costs beyond the fixed part), and
  ``rebuild (Richardson)``: the same by the Richardson differences (six rebuilds), for comparison;
- ``builder (cs)``: the complex-step rebuild's model build alone (the builder and the model object, under
  ``complex_step_build``, without the runtime arrays): the part of ``rebuild (cs)`` that only a
  builder differentiating in several directions at once could share between the parameters;
- ``values``: :func:`pwlreduce.sensitivity.orbit_values` (the orbit with the extrema of every
  output, their times and the Floquet multipliers: the quantities, no derivative);
- ``forward``: :func:`pwlreduce.sensitivity.orbit_sensitivity` with one parameter (all outputs'
  extrema, their times, ``floquet_max_abs``);
- ``grad p``: the gradient of one objective (``x1_max``, the first output's maximum) in p
  parameters, p = 1, 2, …, up to 10 or the model's number of parameters (ε first, then the
  model's parameters in sorted order): :func:`pwlreduce.sensitivity.orbit_gradient` (the adjoint)
  and, for comparison, ``orbit_sensitivity`` with the p parameters (forward).

and prints each time (the best of the rounds) and its ratio to ``orbit`` and to ``values`` of
the same run, and ``paired``: the median over the rounds of each round's time over that round's
``orbit`` (``warm orbit`` for the warm cases), which the machine's drift between rounds does not
move (the best times of two cases may come from rounds at different speeds).  Each timed call
follows an untimed ``gc.collect()`` and an untimed clear of the models ``orbit_sensitivity`` keeps
(``_orbit._BUILT``), so that every case builds its models, as ``orbit`` does.

The ``warm`` cases are the cost at a new frequency of a parameter point whose models are built,
what each frequency of a design's band or a peak's location costs: ``warm orbit`` shoots a built
model, ``warm forward`` and ``warm grad p adjoint`` are the same calls as above with the models
kept; each call takes a new Ω (Ω (1 + 1e-7 n), the n-th call), so that the runtime forms at Ω are
computed every time.  Their ratios are to ``warm orbit``.  Writes nothing;
the numbers quoted in docs/sensitivity.md and bench/results/sensitivity.md are this script's output.
"""

from __future__ import annotations

import argparse
import gc
import time
import warnings

import numpy as np

from pwlreduce._util import complex_step_build
from pwlreduce.models.catalog import system_builder
from pwlreduce.periodic import ShootingOptions, shoot
from pwlreduce.reduction.build import build_model
from pwlreduce.sensitivity import orbit_sensitivity, orbit_values
from pwlreduce.sensitivity._orbit import _BUILT, COMPLEX_STEP, RuntimeDerivative, _problem, array_derivative

try:  # (the adjoint; absent before it was added)
    from pwlreduce.sensitivity import orbit_gradient
except ImportError:  # pragma: no cover
    orbit_gradient = None

CASES = (
    ("bilinear-damping", 0.9, "c_plus"),
    ("bilinear-stiffness", 1.0, "k_minus"),
    ("half-car", 8.0, "zeta_f_plus"),
    ("clearance", 1.0, "gap"),
)
OBJECTIVE = "x1_max"
P_MAX = 10


def _cs_build(pb, param: str):
    """The model of a complex-step rebuild in ``param`` (ComplexStepDerivative's build, alone)."""
    with warnings.catch_warnings(), complex_step_build():
        warnings.simplefilter("ignore")
        p = complex(pb.p0[param], COMPLEX_STEP * max(abs(pb.p0[param]), 1.0))
        return pb.make(p, pb.values) if param == "eps" else pb.make(pb.eps, {**pb.values, param: p})


def _cases(model: str, omega: float, param: str, variant: str = "full") -> dict:
    eps, build = system_builder(model)
    names = ["eps", *sorted(build(eps, {}).params)][:P_MAX]
    opts = ShootingOptions(tol=1e-12)
    pb = _problem(model, omega, [param], variant, None, None, None, 1, 1, 1e-3, "bench")
    out = {
        "orbit": lambda: shoot(build_model(build(eps, {}), variant, 1), omega, None, n_periods=1, options=opts),
        "build": lambda: build_model(build(eps, {}), variant, 1).runtime(omega),
        "rebuild (cs)": lambda: array_derivative(pb, param, pb.rt, 1e-3),
        "builder (cs)": lambda: _cs_build(pb, param),
        "rebuild (Richardson)": lambda: RuntimeDerivative(pb.make, pb.eps, pb.values, param, pb.p0[param], pb.rt, 1e-3),
        "values": lambda: orbit_values(model, omega, variant),
        "forward": lambda: orbit_sensitivity(model, omega, [param], variant),
    }
    ps = sorted({1, 2, 3, 5, len(names)})
    for p in ps:
        if orbit_gradient is not None:
            out[f"grad {p} adjoint"] = lambda p=p: orbit_gradient(model, omega, OBJECTIVE, names[:p], variant)
        out[f"grad {p} forward"] = lambda p=p: orbit_sensitivity(model, omega, names[:p], variant)
    built = build_model(build(eps, {}), variant, 1)
    count = iter(range(1, 10**9))

    def new_omega() -> float:
        return omega * (1 + 1e-7 * next(count))

    out["warm orbit"] = lambda: shoot(built, new_omega(), None, n_periods=1, options=opts)
    out["warm forward"] = lambda: orbit_sensitivity(model, new_omega(), [param], variant)
    if orbit_gradient is not None:
        out[f"warm grad {ps[-1]} adjoint"] = lambda: orbit_gradient(model, new_omega(), OBJECTIVE, names, variant)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--models", nargs="*", default=[c[0] for c in CASES])
    ap.add_argument("--variant", default="full", help="full (default) or a continuous ROM (min, max, far-field, ...)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    for model, omega, param in CASES:
        if model not in args.models:
            continue
        cases = _cases(model, omega, param, args.variant)
        times: dict[str, list[float]] = {k: [] for k in cases}
        for rnd in range(args.rounds + 1):  # round 0: warm-up, untimed
            for k, fn in cases.items():
                if not k.startswith("warm"):
                    _BUILT.clear()  # (untimed: every case but the warm ones builds its models)
                gc.collect()  # (untimed: else the cyclic collector's passes land on whichever case crosses its thresholds)
                t0 = time.perf_counter()
                fn()
                dt = time.perf_counter() - t0
                if rnd:
                    times[k].append(dt)
        best = {k: min(v) for k, v in times.items()}
        what = "full model" if args.variant == "full" else f"{args.variant} ROM"
        print(f"\n{model}, {what}, Ω = {omega:g} (best of {args.rounds} alternated rounds)")
        print(f"  {'case':<22} {'time [ms]':>10} {'/ orbit':>8} {'/ values':>9} {'paired':>7}")
        for k, t in best.items():
            ref = "warm orbit" if k.startswith("warm") else "orbit"
            # (the median over the rounds of the case's time over its round's reference: the
            # machine's drift between rounds cancels in each round's ratio)
            paired = float(np.median(np.array(times[k]) / np.array(times[ref])))
            print(f"  {k:<22} {1e3 * t:10.2f} {t / best[ref]:8.2f} {t / best['values']:9.2f} {paired:7.2f}")


if __name__ == "__main__":
    main()
