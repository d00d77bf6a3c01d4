"""The forward sensitivities from each base segment's exponential (``SENSITIVITY_PATH = "segments"``,
the default) against the augmented model through the engine (``"engine"``, the former path) and
against the adjoint (an independent backward pass)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import pwlreduce.sensitivity._orbit as orbit_mod
from pwlreduce.errors import NotDifferentiableError
from pwlreduce.sensitivity import orbit_gradient, orbit_sensitivity

CASES = [
    ("bilinear-damping", 0.9, ["c_plus", "eps", "k"], "full"),
    ("bilinear-stiffness", 1.0, ["k_minus", "c"], "full"),
    ("half-car", 8.0, ["zeta_f_plus", "M", "eps"], "full"),
    ("clearance", 1.0, ["gap", "k_c"], "full"),
    ("bilinear-damping", 0.9, ["c_plus", "omega"], "auto"),
    # (y2's maximum at a kink of the auto ROM's lift: both paths follow its crossing)
    ("bilinear-stiffness", 1.0, ["k_minus", "eps"], "auto"),
]

# where the engine's augmented run itself is off (the ladder of its nearly defective matrices): the
# fast states' maxima, whose derivatives the segments' path and the adjoint agree on to 1e-13
ENGINE_OFF = {
    ("bilinear-stiffness", "c", "y2_max"),
    ("bilinear-stiffness", "k_minus", "y2_max"),
    ("clearance", "k_c", "y2_max"),
}


def _both(model, omega, params, variant, monkeypatch):
    got = {}
    for path in ("engine", "segments"):
        monkeypatch.setattr(orbit_mod, "SENSITIVITY_PATH", path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got[path] = orbit_sensitivity(model, omega, params, variant)
    return got["engine"], got["segments"]


@pytest.mark.parametrize(("model", "omega", "params", "variant"), CASES)
def test_segments_match_the_engine_path(model, omega, params, variant, monkeypatch):
    old, new = _both(model, omega, params, variant, monkeypatch)
    assert new.values == old.values
    assert new.not_differentiable == old.not_differentiable
    for p in params:
        for key, want in (("orbit_derivative", old.orbit_derivative[p]), ("period_map", old.period_map_derivative[p])):
            got = new.orbit_derivative[p] if key == "orbit_derivative" else new.period_map_derivative[p]
            assert np.max(np.abs(got - want)) <= 1e-10 * max(1.0, np.max(np.abs(want))), (p, key)
        scale = max(abs(v) for v in old.derivatives[p].values())
        assert set(new.derivatives[p]) == set(old.derivatives[p])
        for name, want in old.derivatives[p].items():
            if (model, p, name) in ENGINE_OFF:
                continue
            assert abs(new.derivatives[p][name] - want) <= 1e-10 * max(abs(want), 1e-6 * scale), (p, name)


@pytest.mark.parametrize(("model", "omega", "params", "variant"), CASES[:4])
def test_segments_match_the_adjoint(model, omega, params, variant):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity(model, omega, params, variant)
        checked = 0
        for name in res.values:
            if "_t_" in name or not name.endswith(("_max", "_min")) or name in res.not_differentiable:
                continue
            try:
                g = orbit_gradient(model, omega, name, params, variant)
            except NotDifferentiableError:
                continue
            for p in params:
                want = g.gradient[p]
                assert abs(res.derivatives[p][name] - want) <= 1e-10 * max(1.0, abs(want)), (name, p)
            checked += 1
    assert checked >= 4


@pytest.mark.parametrize(("model", "omega", "params", "variant"), CASES)
def test_batched_extrema_match_one_at_a_time(model, omega, params, variant, monkeypatch):
    # the extrema's derivatives from the segments' stacked exponential (_extremum_derivatives)
    # against one extremum at a time
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batched = orbit_sensitivity(model, omega, params, variant)
        monkeypatch.setattr(orbit_mod._SegmentSensitivity, "_extremum_derivatives", lambda self, jobs: {})
        single = orbit_sensitivity(model, omega, params, variant)
    assert batched.not_differentiable == single.not_differentiable
    for p in params:
        assert set(batched.derivatives[p]) == set(single.derivatives[p])
        for name, want in single.derivatives[p].items():
            assert abs(batched.derivatives[p][name] - want) <= 1e-12 * max(1.0, abs(want)), (p, name)
