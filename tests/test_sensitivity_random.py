"""Orbit and extrema sensitivities of seeded random hinge systems against Richardson differences.

:func:`systems.random_hinge_builder` draws small slow–fast hinge systems (2–3 elements: slow
normals, mixed slow/fast normals, parallel pairs with offsets; attracting fast blocks in every
region) with named parameters (an element's offset ``b0``, the forcing's factor ``a``).  For the
full model and the auto ROM, every derivative of :func:`orbit_sensitivity` (the orbit's state,
the outputs' extrema and their times, the Floquet multiplier) is compared with a
Richardson-extrapolated central difference of the recomputed quantities (h, h/2, h/4 with
h = 1e-3 |p|, 3e-3 |p| or 1e-2 |p|: it must match one of them), to 1e-8 relative (with the floor of tests/test_sensitivity.py for the times of flat
extrema).  Draws whose orbit crosses no surface, is unstable (not the unique attractor that the
differences from the same start find), grazes, or is not found are skipped; the first draws that
qualify are checked.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from systems import random_hinge_builder

from pwlreduce._util import richardson as _richardson
from pwlreduce.errors import ConvergenceError, NotDifferentiableError
from pwlreduce.sensitivity import orbit_sensitivity, orbit_values

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

OMEGA = 1.0
PARAMS = ("b0", "a")


def _draws(n_wanted: int, variant: str, seeds=range(40)):
    """The first ``n_wanted`` seeds whose orbit qualifies, with their sensitivities."""
    got = []
    for seed in seeds:
        model = random_hinge_builder(seed, 2 + seed % 2)
        try:
            res = orbit_sensitivity(model, OMEGA, PARAMS, variant)
        except (NotDifferentiableError, ConvergenceError):
            continue
        if not res.orbit.stable or res.orbit.crossings.sum() == 0:
            continue
        got.append((seed, model, res))
        if len(got) == n_wanted:
            break
    return got


def _reference(model, res, variant, p, h_rel):
    z0, p0 = res.orbit.z0, res.parameter_values[p]
    h = h_rel * abs(p0)
    d, dz = [], []
    for hh in (h, h / 2, h / 4):
        v = [orbit_values(model, OMEGA, variant, values={p: p0 + sg * hh}, z0=z0) for sg in (1, -1)]
        if any(not np.array_equal(x[1].crossings, res.orbit.crossings) for x in v):
            return None  # (the switching changes within the step: a grazing nearby)
        d.append({k: (v[0][0][k] - v[1][0][k]) / (2 * hh) for k in v[0][0]})
        dz.append((v[0][1].z0 - v[1][1].z0) / (2 * hh))
    return {k: float(_richardson([np.array(x[k]) for x in d])) for k in d[0]}, _richardson(dz)


def _check(model, res, variant, h_rels=(1e-3, 3e-3, 1e-2), rtol=1e-8):
    """Every derivative against the references of steps ``h_rels``: it must match one of them (a
    large step is truncation-limited, a small one noise-limited for the times of flat extrema)."""
    z0 = res.orbit.z0
    worst = 0.0
    for p in res.params:
        p0 = res.parameter_values[p]
        refs = [r for r in (_reference(model, res, variant, p, h) for h in h_rels) if r is not None]
        if not refs:
            pytest.skip(f"the switching changes within the steps of {p} (a grazing nearby)")
        errs: dict = {}
        for ref, ref_z in refs:
            scale_z = float(np.abs(ref_z).max()) + 1e-3 * float(np.abs(z0).max()) / abs(p0)
            e = float(np.abs(res.orbit_derivative[p] - ref_z).max()) / scale_z
            errs["z0"] = min(errs.get("z0", np.inf), e)
            for name, dv in res.derivatives[p].items():
                size = res.values["period"] if "_t_" in name else abs(res.values[name])
                e = abs(dv - ref[name]) / (abs(ref[name]) + 1e-3 * size / abs(p0))
                errs[name] = min(errs.get(name, np.inf), e)
            if max(errs.values()) <= 0.1 * rtol:
                break
        name = max(errs, key=errs.get)
        assert errs[name] <= rtol, (p, name, errs[name])
        worst = max(worst, errs[name])
    return worst


def test_random_hinge_systems_full():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        draws = _draws(3, "full")
        assert len(draws) == 3
        for seed, model, res in draws:
            _check(model, res, "full")


def test_random_hinge_systems_auto_rom():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        draws = _draws(1, "auto", seeds=(1, 3, 5, 6))
        assert draws
        for seed, model, res in draws:
            _check(model, res, "auto")


@pytest.mark.parametrize("variant", ["full", "auto"])
def test_random_hinge_system_omega(variant):
    """∂/∂Ω at fixed phase (OmegaDerivative) on a random 3-element hinge system (keyed regions of the ROM)."""
    model = random_hinge_builder(1, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity(model, OMEGA, ["omega"], variant)
        d = []
        for h in (1e-3, 5e-4, 2.5e-4):
            v = [orbit_values(model, OMEGA + sg * h, variant, z0=res.orbit.z0)[0] for sg in (1, -1)]
            d.append({k: (v[0][k] - v[1][k]) / (2 * h) for k in v[0]})
    for name, dv in res.derivatives["omega"].items():
        ref = float(_richardson([np.array(x[name]) for x in d]))
        size = res.values["period"] if "_t_" in name else abs(res.values[name])
        assert abs(dv - ref) <= 1e-8 * (abs(ref) + 1e-3 * size), (name, dv, ref)
