"""The runtime arrays' complex step against their Richardson differences, per model and variant.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/complex_step_check.py [FILTER]

For the full models, the ROMs (tabled and keyed selectors) and the system files of ``CASES`` it
takes dA/dp of A ∈ {M, N, L, K, S_z, S_phi} once by :class:`~pwlreduce.sensitivity._orbit.ComplexStepDerivative`
(one build at p + i h) and once by :class:`~pwlreduce.sensitivity._orbit.RuntimeDerivative` (six
rebuilds, Richardson-extrapolated, error O(h⁶), h = 1e-3 |p|), and prints the largest difference
relative to max |A'|, per array and over all of them, and the time of each (one call, not a
benchmark).  A build that refuses the complex value is printed as such.  ``FILTER`` keeps the
cases whose model or file name contains it.
"""

from __future__ import annotations

import sys
import time
import tomllib
import warnings

import numpy as np

from pwlreduce.sensitivity import _orbit as O

CASES = [("bilinear-damping", v, None, "c_minus") for v in ("full", "min", "max", "critical", "auto", "far-field")]
CASES += [("bilinear-damping", v, None, "c_minus") for v in ("plus", "minus")]
CASES += [("bilinear-damping", "min", None, "eps"), ("bilinear-damping", "auto", None, "eps")]
CASES += [("bilinear-stiffness", v, None, "k_minus") for v in ("min", "auto", "critical")]
CASES += [("half-car", "auto", None, "zeta_f_plus"), ("half-car", "min", None, "zeta_f_plus")]
CASES += [
    ("clearance", "auto", None, "gap"),
    ("clearance", "min", None, "k_c"),
    ("clearance", "far-field", None, "gap"),
]
CASES += [(None, v, "examples/quarter_car.toml", None) for v in ("full", "auto", "min")]
CASES += [(None, v, "examples/quarter_car_bump.toml", "k_b") for v in ("full", "auto", "min")]


def main() -> None:
    warnings.simplefilter("ignore")
    cases = CASES if len(sys.argv) < 2 else [c for c in CASES if sys.argv[1] in (c[0] or c[2])]
    for model, variant, path, name in cases:
        if name is None:  # a system file's first parameter
            with open(path, "rb") as fh:
                name = sorted(tomllib.load(fh)["parameters"])[0]
        pb = O._problem(model, 1.0, [name], variant, None, None, path, 1, 1, 1e-3, "check")
        rt = pb.rt
        what = f"{model or path} {variant} {name}" + (" (keyed)" if rt.selector.keyed else "")
        try:
            t0 = time.perf_counter()
            cs = O.ComplexStepDerivative(pb.make, pb.eps, pb.values, name, pb.p0[name], rt)
            t1 = time.perf_counter()
        except O.ComplexStepError as exc:
            print(f"{what}: complex step refused: {str(exc)[:200]}")
            continue
        rd = O.RuntimeDerivative(pb.make, pb.eps, pb.values, name, pb.p0[name], rt, 1e-3)
        t2 = time.perf_counter()
        a, b = cs.rows(0, rt.n_regions), rd.rows(0, rt.n_regions)
        a.update(S_z=cs.dS_z, S_phi=cs.dS_phi)
        b.update(S_z=rd.dS_z, S_phi=rd.dS_phi)
        scale = max(np.max(np.abs(v), initial=0.0) for v in b.values())
        each = " ".join(f"{k}:{np.max(np.abs(a[k] - b[k]), initial=0.0) / scale:.0e}" for k in a)
        worst = max(np.max(np.abs(a[k] - b[k]), initial=0.0) for k in a) / scale
        print(
            f"{what}: {rt.n_regions} regions, max |cs − Richardson| / max |A'| = {worst:.1e} ({each}); "
            f"cs {1e3 * (t1 - t0):.1f} ms, Richardson {1e3 * (t2 - t1):.1f} ms",
            flush=True,
        )


if __name__ == "__main__":
    main()
