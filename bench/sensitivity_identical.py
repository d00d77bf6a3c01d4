"""Whether two versions give the same parameter sensitivities (for changes meant to be faster only).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/sensitivity_identical.py dump OUT.pkl
    .venv/bin/python bench/sensitivity_identical.py compare BEFORE.pkl AFTER.pkl

``dump`` writes, for the four models of bench/bench_sensitivity.py (full model, ``min`` and ``auto``
ROMs) and the example system files quarter_car_bump.toml, quarter_car.toml and clearance.toml (full
model and ``min`` ROM at Ω = 0.9 and 1), every value, derivative, orbit derivative and
not-differentiable reason of :func:`~pwlreduce.sensitivity.orbit_sensitivity` in ε and all the
model's parameters (at most 10), and the gradient of ``x1_max`` by
:func:`~pwlreduce.sensitivity.orbit_gradient` in the same parameters (an error's text instead where
one is raised).  Run it with PYTHONPATH at each version's src.  ``compare`` prints the largest
relative difference of all the numbers (0 for bit-identical results) and fails on a different key,
error or reason.
"""

from __future__ import annotations

import pickle
import sys
import warnings

import numpy as np

CASES = (("bilinear-damping", 0.9), ("bilinear-stiffness", 1.0), ("half-car", 8.0), ("clearance", 1.0))
SYSTEM_FILES = ("quarter_car_bump.toml", "quarter_car.toml", "clearance.toml")


def _record(s) -> dict:
    return {
        "values": dict(s.values),
        "derivatives": {p: dict(d) for p, d in s.derivatives.items()},
        "bad": dict(s.not_differentiable),
        "dz": {p: np.array(v) for p, v in s.orbit_derivative.items()},
    }


def dump(path: str) -> None:
    from pwlreduce.models.catalog import system_builder
    from pwlreduce.sensitivity import orbit_gradient, orbit_sensitivity

    warnings.simplefilter("ignore")
    out: dict = {}

    def both(key, omega, names, variant, model=None, system_file=None):
        kw = {"system_file": system_file} if system_file else {}
        try:
            out[(*key, "sens")] = _record(orbit_sensitivity(model, omega, names, variant, **kw))
        except Exception as exc:  # (the refusal itself must be the same)
            out[(*key, "sens")] = repr(exc)
        try:
            g = orbit_gradient(model, omega, "x1_max", names, variant, **kw)
            out[(*key, "grad")] = {"value": g.value, "t": g.t, "gradient": dict(g.gradient)}
        except Exception as exc:
            out[(*key, "grad")] = repr(exc)

    for model, omega in CASES:
        eps, build = system_builder(model)
        names = ["eps", *sorted(build(eps, {}).params)][:10]
        for variant in ("full", "min", "auto"):
            both((model, variant), omega, names, variant, model=model)
    for sf in SYSTEM_FILES:
        path_sf = f"src/pwlreduce/examples/{sf}"
        eps, build = system_builder(None, path_sf)
        names = ["eps", *sorted(build(eps, {}).params)][:10]
        for variant in ("full", "min"):
            for omega in (0.9, 1.0):
                both((sf, variant, omega), omega, names, variant, system_file=path_sf)
    with open(path, "wb") as fh:
        pickle.dump(out, fh)
    errors = [k for k, v in out.items() if isinstance(v, str)]
    print(f"{len(out)} entries, {len(errors)} raised")


def compare(a_path: str, b_path: str) -> None:
    with open(a_path, "rb") as fh:
        a = pickle.load(fh)
    with open(b_path, "rb") as fh:
        b = pickle.load(fh)
    if a.keys() != b.keys():
        raise SystemExit(f"different cases: {sorted(map(str, set(a) ^ set(b)))}")
    worst, where, count = 0.0, None, 0

    def walk(x, y, key):
        nonlocal worst, where, count
        if isinstance(x, dict):
            if x.keys() != y.keys():
                raise SystemExit(f"{key}: different names {sorted(set(x) ^ set(y))}")
            for k in x:
                walk(x[k], y[k], (*key, k))
        elif isinstance(x, str):
            if x != y:
                raise SystemExit(f"{key}: {x!r} against {y!r}")
        else:
            u, v = np.asarray(x, float), np.asarray(y, float)
            count += u.size
            if not np.array_equal(np.isnan(u), np.isnan(v)):
                raise SystemExit(f"{key}: NaN in one only")
            ok = ~np.isnan(u)
            d = np.where(u[ok] == v[ok], 0.0, np.abs(u[ok] - v[ok]) / np.maximum(np.abs(u[ok]), 1e-300))
            if d.size and float(d.max()) > worst:
                worst, where = float(d.max()), key

    for k in a:
        walk(a[k], b[k], (k,))
    print(
        f"{len(a)} cases, {count} numbers: largest relative difference {worst:.3g}" + (f" at {where}" if where else "")
    )


def cli(dump_fn, usage: str) -> None:
    """``dump OUT.pkl`` or ``compare BEFORE.pkl AFTER.pkl`` from the command line (else the usage)."""
    if len(sys.argv) == 3 and sys.argv[1] == "dump":
        dump_fn(sys.argv[2])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        compare(sys.argv[2], sys.argv[3])
    else:
        raise SystemExit(usage)


if __name__ == "__main__":
    cli(dump, __doc__)
